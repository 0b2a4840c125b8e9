# @package _global_
# One cell of the paper's tables: the highway scenario with 30 surrounding vehicles.
defaults:
  - override /env: highway

env:
  vehicles_count: 30
