# env=intersection: the unsignalized T-intersection of the paper's Table I
# (bida.config.IntersectionEnvConfig).
defaults:
  - intersection_schema
