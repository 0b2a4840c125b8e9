"""Backend-neutral definitions both the highway-env scenarios and the batched worlds use."""
