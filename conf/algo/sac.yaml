defaults:
  - sac_schema
  - _self_

name: sac
