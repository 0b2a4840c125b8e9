# env=highway: the multi-lane highway of the paper's Table I (bida.config.HighwayEnvConfig).
defaults:
  - highway_schema
