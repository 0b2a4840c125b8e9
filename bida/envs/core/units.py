"""Units: the configs speak km/h, the models m/s."""

KMH = 1 / 3.6
"""m/s per km/h."""
