defaults:
  - trpo_schema
  - _self_

name: trpo
