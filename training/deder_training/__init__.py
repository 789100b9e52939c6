"""Offline side of DeDer: simulator, expert data, rationale dataset, distillation, evaluation, bags."""

__version__ = "0.1.0"
