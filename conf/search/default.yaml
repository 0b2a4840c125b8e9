# The tree search of BIDA (paper Sec. II-B, Algorithm 1) and the plain-MCTS baseline; the root
# config's `method=bida|mcts` picks which (PUCT + networks, or UCB1 + random rollouts).
simulations: 100      # budget: simulations (= new nodes at most) per decision
parallel: 16          # wave size: simulations per root run at once, spread by virtual visits (1: sequential);
                      # a wave deepens the tree by one level at most, so depth <= simulations / parallel
max_depth: 8          # deepest node, in decisions below the root (0.5 s each at 2 Hz)
c: 1.5                # eq. 10: weight of the prior-scaled exploration term (bida)
ucb_c: 1.414          # UCB1's exploration constant (mcts)
gamma: 0.95           # discount; match the value network's training gamma (SAC default 0.95)
rollout_horizon: 4    # mcts: random-action decisions simulated after a new leaf (no bootstrap)
normalize_q: true     # selection sees Q min-max normalised over the root's tree (MuZero style)
decision: visits      # root's chosen child: visits (most visited, ties by Q) or q (highest Q)
model_dt: 0.125       # transition model's ego integration step [s]; divides 1 / policy_frequency
