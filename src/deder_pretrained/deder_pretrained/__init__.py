"""The pretrained-policy base of Φ_R and Φ_P: checkpoint directories, the policy base class, L's likelihood."""

__version__ = "0.1.0"
