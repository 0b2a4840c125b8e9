"""Baseline decision-makers that need no training."""
