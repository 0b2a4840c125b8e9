"""bida: bi-level interaction decision-making for autonomous vehicles."""

__version__ = "0.1.0"
