"""Reinforcement learning: algorithm configurations (training lands here)."""
