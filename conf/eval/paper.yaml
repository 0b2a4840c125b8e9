# @package _global_
# The paper's evaluation (Sec. III-C, Tables II-IV): 200 seeded test episodes per scenario,
# number of SVs and method. One command runs all 6 x 4 cells, both cores (joblib), the networks
# of each scenario from its own training run (an interpolation picks it per job):
#   python -m bida.evaluate -m +eval=paper 'checkpoint=outputs/sac_${env.name}'
# (add env.backend=torch for the same in closed loop on the batched world, every episode of a cell
# at once; env.backend=torch eval.closed_loop=false for the decision-level variant)
#   python -m bida.report multirun/paper --paper-figures
# The scenario and its number of SVs are swept together as one choice of eval/cell (the
# densities differ per scenario); restrict a sweep on the command line, e.g.
#   python -m bida.evaluate -m +eval=paper +eval/cell=intersection_6 method=rule,mcts
defaults:
  - override /hydra/launcher: joblib

eval:
  episodes: 200
  progress: false     # two jobs share the terminal

hydra:
  launcher:
    n_jobs: 2         # both cores of a 2-core machine; more where there are more
  sweep:
    dir: multirun/paper
    subdir: ${env.name}_${env.vehicles_count}/${method}
  sweeper:
    # the longest jobs first (the densest cells, the search baselines), so that the two cores
    # end together instead of one running the last long job alone
    params:
      +eval/cell: intersection_10,highway_30,highway_20,intersection_8,intersection_6,highway_10
      method: mcts,rule,bida,sac
