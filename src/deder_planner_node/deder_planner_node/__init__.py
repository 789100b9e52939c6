"""Planning-policy Phi_P (GPT-2) and the PlannerNode."""

__version__ = "0.1.0"
