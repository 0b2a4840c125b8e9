# @package _global_
# One cell of the paper's tables: the intersection scenario with 8 surrounding vehicles.
defaults:
  - override /env: intersection

env:
  vehicles_count: 8
