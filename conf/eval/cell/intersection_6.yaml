# @package _global_
# One cell of the paper's tables: the intersection scenario with 6 surrounding vehicles.
defaults:
  - override /env: intersection

env:
  vehicles_count: 6
