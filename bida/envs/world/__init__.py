"""The batched torch twin of the scenarios: B environments stepped at once as tensors."""
