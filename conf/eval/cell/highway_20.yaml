# @package _global_
# One cell of the paper's tables: the highway scenario with 20 surrounding vehicles.
defaults:
  - override /env: highway

env:
  vehicles_count: 20
