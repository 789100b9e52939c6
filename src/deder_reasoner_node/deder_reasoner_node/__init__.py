"""Reasoning-policy Phi_R (T5 + soft prompt pools + prompted attention Psi) and the ReasonerNode."""

__version__ = "0.1.0"
