"""Figures: scene renderings (and, with training, reward curves)."""
