"""The batched torch twin of the scenarios: B scenes stepped at once as tensors."""
