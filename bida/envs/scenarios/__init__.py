"""The scenarios on highway-env: gymnasium envs built from highway-env's road and vehicle
primitives, with our traffic, pedestrians, reward and metrics."""
