"""The batched tree search: hand-built tensor MDPs with known values, waves of walkers, and the
constant-velocity models of the highway and the T-intersection."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from bida.config import compose
from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.core.observation import FEATURES
from bida.envs.core.vehicle import MODEL
from bida.envs.world import intersection as junction
from bida.envs.world.highway import IDLE, LANE_LEFT, LANE_RIGHT, SLOWER, HighwayWorld
from bida.envs.world.intersection import IntersectionWorld
from bida.errors import ConfigError
from bida.rl.agent import Agent, PolicyNet, StateValueNet
from bida.rl.networks import NetworkSpec
from bida.search import (
    HighwayModel,
    IntersectionModel,
    Root,
    SearchConfig,
    Step,
    make_model,
    make_policy,
    module_prior,
    module_value,
    search,
)
from bida.search.config import Prediction
from bida.search.gumbel import GumbelRoot, GumbelSettings, halving_plan


class TableMDP:
    """A deterministic MDP given as tables: ``next_state[s, a]``, ``reward[s, a]``,
    ``terminal[s]``, legal actions ``allowed[s, a]`` (all by default); the observation is the
    one-hot state, so a value / prior function is a table lookup ``observation @ table``. No
    context."""

    def __init__(
        self,
        next_state: torch.Tensor,
        reward: torch.Tensor,
        terminal: torch.Tensor,
        allowed: torch.Tensor | None = None,
    ):
        self.next_state, self.reward, self.terminal = next_state, reward, terminal
        self.n_states, self.n_actions = next_state.shape
        self.allowed = torch.ones_like(next_state, dtype=torch.bool) if allowed is None else allowed

    def root(self, states: list[int]) -> Root:
        b = [len(states)]
        return Root(TensorDict({}, batch_size=b), TensorDict({"s": torch.tensor(states)}, b))

    def observe(self, context: TensorDict, state: TensorDict) -> torch.Tensor:
        return torch.nn.functional.one_hot(state["s"], self.n_states).double()

    def legal(self, context: TensorDict, state: TensorDict) -> torch.Tensor:
        return self.allowed[state["s"]]

    def step(self, context: TensorDict, state: TensorDict, action: torch.Tensor) -> Step:
        s, nxt = state["s"], self.next_state[state["s"], action]
        out = TensorDict({"s": nxt}, batch_size=state.batch_size)
        return Step(out, self.reward[s, action], self.terminal[nxt], self.observe(context, out))


def tree_mdp(actions: int, depth: int, seed: int = 0) -> TableMDP:
    """A full tree of `actions` branches and `depth` levels (state s, action a -> s A + a + 1),
    rewards uniform in [0, 1), terminal leaves."""
    n = sum(actions**d for d in range(depth + 1))
    inner = n - actions**depth
    reward = torch.rand(
        n, actions, generator=torch.Generator().manual_seed(seed), dtype=torch.float64
    )
    s = torch.arange(n)[:, None]
    next_state = (s * actions + torch.arange(actions) + 1).clamp(max=n - 1)
    terminal = torch.arange(n) >= inner
    return TableMDP(next_state, reward, terminal)


def optimal_root_q(mdp: TableMDP, gamma: float) -> torch.Tensor:
    v = torch.zeros(mdp.n_states, dtype=torch.float64)
    for s in reversed(range(mdp.n_states)):
        if not mdp.terminal[s]:
            v[s] = (mdp.reward[s] + gamma * v[mdp.next_state[s]]).max()
    return mdp.reward[0] + gamma * v[mdp.next_state[0]]


def run(model, root, config, prior=None, value=None, seed=0, method="bida"):
    """One search with the policy of `method` (``bida``: PUCT with `prior` and `value`)."""
    return search(model, root, config, make_policy(method, config, prior, value), seed)


def zero_value(observation: torch.Tensor) -> torch.Tensor:
    return torch.zeros(observation.shape[:-1], dtype=observation.dtype)


def uniform_prior(actions: int):
    return lambda observation: torch.full((*observation.shape[:-1], actions), 1.0 / actions)


@pytest.mark.parametrize("parallel", [1, 16])
@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_root_q_converges_to_the_optimal_values(method, parallel):
    """Q is a mean of returns of real paths raised to the best held path's (rewards >= 0, leaf
    value 0): a lower bound of Q* that rises to it as the tree grows, and is Q* once every node
    is added (solved); PUCT / UCB1 at the root, so the budget is spent whole."""
    mdp = tree_mdp(actions=3, depth=5)
    gamma = 0.9
    truth = optimal_root_q(mdp, gamma).float()
    best = int(truth.argmax())
    errors = []
    for budget in (40, 150, mdp.n_states - 1):
        config = SearchConfig(
            simulations=budget, parallel=parallel, max_depth=5, gamma=gamma, root="puct"
        )
        result = run(mdp, mdp.root([0]), config, uniform_prior(3), zero_value, method=method)
        q, visited = result.tree.child_q[0, 0], result.tree.child_visits[0, 0] > 0
        assert (q[visited] <= truth[visited] + 1e-5).all()
        assert int(result.tree.n_nodes[0]) == budget + 1  # every simulation a new node
        errors.append(float((truth - q)[visited].max()))
    assert errors[0] > 1e-3  # a part of the tree: some visited edge below its Q*
    assert bool(result.tree.solved[0, 0]) and errors[2] < 1e-5
    torch.testing.assert_close(result.tree.child_q[0, 0], truth)
    assert int(result.action) == best


@pytest.mark.parametrize("parallel", [1, 4])
def test_perfect_value_depth_one_picks_the_optimal_action(parallel):
    # greedy on the immediate reward picks action 0; with V* action 1 is best; the prior leans
    # to action 0
    gamma = 0.9
    reward = torch.tensor([[1.0, 0.2, 0.5, 0.0]] + [[0.0] * 4] * 4, dtype=torch.float64)
    next_state = torch.tensor([[1, 2, 3, 4]] + [[0] * 4] * 4)
    mdp = TableMDP(next_state, reward, torch.zeros(5, dtype=torch.bool))
    v_star = torch.tensor([0.0, 0.0, 2.0, 0.4, 1.2], dtype=torch.float64)
    prior_table = torch.tensor([[0.4, 0.2, 0.2, 0.2]] * 5, dtype=torch.float64)
    config = SearchConfig(simulations=20, parallel=parallel, max_depth=1, gamma=gamma)
    result = run(mdp, mdp.root([0]), config, lambda o: o @ prior_table, lambda o: o @ v_star)
    q, visits = result.tree.child_q[0, 0], result.tree.child_visits[0, 0]
    expected = reward[0] + gamma * v_star[1:]
    assert int(result.action) == 1 == int(expected.argmax())
    visited = visits > 0
    assert visited[1] and torch.allclose(q[visited], expected[visited].float(), atol=1e-6)
    assert int(result.tree.level.amax()) == 1
    # depth 1: each child is solved (its exact value known) on creation, so the tree is done
    # after one simulation per action, and the root is solved
    assert float(visits.sum()) == 4 and bool(result.tree.solved[0, 0])


@pytest.mark.parametrize("parallel", [1, 16])
def test_terminal_leaves_back_up_zero_not_the_value_function(parallel):
    # action 0 ends the episode (reward -1); the value function says 100 everywhere, which is
    # exact in state 2 (reward 10 forever at gamma 0.9)
    reward = torch.tensor([[-1.0, 0.5], [0.0, 0.0], [10.0, 10.0]], dtype=torch.float64)
    next_state = torch.tensor([[1, 2], [1, 1], [2, 2]])
    mdp = TableMDP(next_state, reward, torch.tensor([False, True, False]))
    gamma = 0.9
    config = SearchConfig(
        simulations=30, parallel=parallel, max_depth=4, gamma=gamma, c=50.0, root="puct"
    )
    hundred = lambda o: torch.full(o.shape[:-1], 100.0, dtype=o.dtype)  # noqa: E731
    tree = run(mdp, mdp.root([0]), config, uniform_prior(2), hundred).tree
    assert float(tree.child_visits[0, 0, 0]) == 1  # a terminal leaf is solved: charged once
    assert float(tree.child_q[0, 0, 0]) == -1.0
    assert float(tree.child_q[0, 0, 1]) == pytest.approx(0.5 + gamma * 100.0, rel=1e-6)
    size = int(tree.n_nodes[0])
    terminal_nodes = tree.terminal[0, :size]
    assert terminal_nodes.any() and (tree.value[0, :size][terminal_nodes] == 0).all()
    parents = tree.parent[0, 1:size]
    assert not tree.terminal[0, parents].any()  # nothing is expanded below a terminal node


@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_a_wave_spreads_its_walkers_by_virtual_visits_within_the_budget(method):
    """One wave of as many walkers as actions from a fresh root tries every action once; a
    budget that is no multiple of the wave is still spent exactly."""
    mdp = tree_mdp(actions=4, depth=3)
    first = SearchConfig(simulations=4, parallel=4, max_depth=3)
    tree = run(mdp, mdp.root([0]), first, uniform_prior(4), zero_value, method=method).tree
    assert torch.equal(tree.child_visits[0, 0], torch.ones(4, dtype=tree.child_visits.dtype))
    assert int(tree.n_nodes[0]) == 5
    config = replace(first, simulations=23, parallel=5)
    tree = run(mdp, mdp.root([0]), config, uniform_prior(4), zero_value, method=method).tree
    assert float(tree.child_visits[0, 0].sum()) == 23
    size = int(tree.n_nodes[0])
    assert size <= 24 and (tree.parent[0, 1:size] >= 0).all()


class CountingMDP(TableMDP):
    """A TableMDP that counts every state it steps and remembers each (state, action) pair."""

    def __init__(self, mdp: TableMDP):
        super().__init__(mdp.next_state, mdp.reward, mdp.terminal)
        self.stepped: list[tuple[int, int]] = []

    def step(self, context, state, action):
        pairs = zip(state["s"].flatten().tolist(), action.flatten().tolist(), strict=True)
        self.stepped += list(pairs)
        return super().step(context, state, action)


@pytest.mark.parametrize("root_rule", ["puct", "gumbel"])
@pytest.mark.parametrize("parallel", [1, 16])
@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_each_simulation_is_one_model_call_for_one_new_node(method, parallel, root_rule):
    """Counted by the model, not the tree: one state stepped per new node, never a (state,
    action) the tree already holds, and the whole budget spent (the tree has room for more)."""
    model = CountingMDP(tree_mdp(actions=4, depth=4))
    config = SearchConfig(
        simulations=100, parallel=parallel, max_depth=4, rollout_horizon=0, root=root_rule
    )
    logits = torch.randn(model.n_states, 4, generator=torch.Generator().manual_seed(0))
    prior = lambda o: torch.softmax(o @ logits.double() * 3.0, -1)  # noqa: E731  (peaked)
    tree = run(model, model.root([0]), config, prior, zero_value, method=method).tree
    new_nodes = int(tree.n_nodes[0]) - 1
    # the Gumbel root of mcts is valued by a rollout (rollout_horizon = 0: no step)
    assert new_nodes == config.simulations == len(model.stepped)
    assert len(set(model.stepped)) == len(model.stepped)


@pytest.mark.parametrize("parallel", [1, 16])
def test_solved_leaves_are_charged_once(parallel):
    """Terminal and depth-limit leaves are backed up once: their edges keep one visit however
    many simulations pass near them, and a solved node has no children."""
    mdp = tree_mdp(actions=3, depth=6)
    config = SearchConfig(simulations=200, parallel=parallel, max_depth=3)
    tree = run(mdp, mdp.root([0]), config, uniform_prior(3), zero_value).tree
    size = int(tree.n_nodes[0])
    leaves = (tree.level[0, :size] == config.max_depth).nonzero().flatten()
    assert len(leaves) > 0 and bool(tree.solved[0, leaves].all())
    parents, actions = tree.parent[0, leaves], tree.action[0, leaves]
    assert (tree.child_visits[0, parents, actions] == 1).all()
    assert not (tree.parent[0, 1:size, None] == leaves).any()  # nothing below a solved leaf


def test_a_root_with_every_action_solved_picks_the_best_exact_q():
    """Depth 1: every child is a solved leaf after one visit each; the visit counts tie, the
    exact Q decides (not the first action, not the prior)."""
    reward = torch.tensor([[0.1, 0.9, 0.5]] + [[0.0] * 3] * 3, dtype=torch.float64)
    next_state = torch.tensor([[1, 2, 3]] + [[0] * 3] * 3)
    mdp = TableMDP(next_state, reward, torch.tensor([False, True, True, True]))
    config = SearchConfig(simulations=50, parallel=1, max_depth=4)
    leaning = lambda o: torch.tensor([0.9, 0.05, 0.05]).expand(*o.shape[:-1], 3)  # noqa: E731
    result = run(mdp, mdp.root([0]), config, leaning, zero_value)
    assert int(result.tree.n_nodes[0]) == 4 and bool(result.tree.solved[0, 0])
    assert int(result.action) == 1


@pytest.mark.parametrize("parallel", [1, 16])
def test_a_solved_root_takes_its_best_exact_q_whatever_the_gumbel_noise(parallel):
    """A collision (-10) the prior leans on beside a success (+10) and another collision, each
    a terminal child: the root is solved after three nodes and the search ends there, before
    any halving. The Gumbel score (noise + logits + sigma(Q) at one visit each) would take a
    collision on some seeds; a solved root's exact values decide instead, on every seed."""
    reward = torch.tensor([[-10.0, 10.0, -10.0]] + [[0.0] * 3] * 3, dtype=torch.float64)
    next_state = torch.tensor([[1, 2, 3]] + [[0] * 3] * 3)
    mdp = TableMDP(next_state, reward, torch.tensor([False, True, True, True]))
    leaning = lambda o: torch.tensor([0.97, 0.015, 0.015]).expand(*o.shape[:-1], 3)  # noqa: E731
    config = SearchConfig(simulations=100, parallel=parallel, max_depth=4, root="gumbel")
    for seed in range(50):
        result = run(mdp, mdp.root([0]), config, leaning, zero_value, seed)
        assert bool(result.tree.solved[0, 0]) and int(result.tree.n_nodes[0]) == 4
        assert int(result.action) == 1, seed


def trap_mdp(depth: int = 7) -> TableMDP:
    """Three actions at every node; action 0 pays 0.1 now, then -0.1 at every step below it
    (a trap whose first step looks good); actions 1 and 2 pay nothing. Q*: -0.40, 0, 0."""
    mdp = tree_mdp(actions=3, depth=depth)
    reward = torch.zeros_like(mdp.reward)
    branch = torch.full((mdp.n_states,), -1)
    for s in range(1, mdp.n_states):
        parent = (s - 1) // 3
        branch[s] = (s - 1) % 3 if parent == 0 else branch[parent]
    reward[0, 0] = 0.1
    reward[~mdp.terminal & (branch == 0)] = -0.1
    return TableMDP(mdp.next_state, reward, mdp.terminal)


def peaked_on_the_trap(observation: torch.Tensor) -> torch.Tensor:
    """0.97 on action 0 at the root (state 0), uniform elsewhere."""
    prior = torch.full((*observation.shape[:-1], 3), 1 / 3, dtype=observation.dtype)
    at_root = observation[..., 0] == 1
    prior[at_root] = torch.tensor([0.97, 0.015, 0.015], dtype=observation.dtype)
    return prior


@pytest.mark.parametrize("parallel", [1, 16])
def test_the_gumbel_root_overrules_a_wrong_prior_where_puct_follows_it(parallel):
    """The prior puts 0.97 on the trap and the value function knows nothing: within 100
    simulations the Gumbel root never takes the trap (20 seeds); PUCT takes it every time (its
    first step's Q stays near the first-play value, and the prior scales the exploration)."""
    mdp = trap_mdp()
    truth = optimal_root_q(mdp, 0.95)
    assert int(truth.argmin()) == 0 and float(truth[0]) < -0.3 and float(truth[1:].min()) == 0
    for rule, trap_taken in (("gumbel", 0), ("puct", 20)):
        config = SearchConfig(simulations=100, parallel=parallel, max_depth=7, root=rule)
        actions = [
            int(run(mdp, mdp.root([0]), config, peaked_on_the_trap, zero_value, seed).action)
            for seed in range(20)
        ]
        assert actions.count(0) == trap_taken, rule


def certain_of_the_trap(observation: torch.Tensor) -> torch.Tensor:
    """1 - 2e-5 on action 0 at the root (11.5 nats above the others), uniform elsewhere."""
    prior = torch.full((*observation.shape[:-1], 3), 1 / 3, dtype=observation.dtype)
    at_root = observation[..., 0] == 1
    prior[at_root] = torch.tensor([1 - 2e-5, 1e-5, 1e-5], dtype=observation.dtype)
    return prior


def test_the_gumbel_root_overrules_even_a_near_certain_prior_through_its_mix():
    """A prior 11.5 nats sure of the trap: sigma(completed Q) spans at most (maxvisit_init +
    max N) * value_scale = 5 + 0.1 max N nats, so on the raw prior (prior_mix 0) the root takes
    the trap on most seeds though its simulations value it lowest; mixed with 5 % uniform (the
    default), never (20 seeds)."""
    mdp = trap_mdp()
    taken = {}
    for mix in (0.0, SearchConfig().prior_mix):
        config = SearchConfig(simulations=100, parallel=16, max_depth=7, prior_mix=mix)
        actions = [
            int(run(mdp, mdp.root([0]), config, certain_of_the_trap, zero_value, seed).action)
            for seed in range(20)
        ]
        taken[mix] = actions.count(0)
    assert taken[0.0] >= 10 and taken[SearchConfig().prior_mix] == 0, taken


@pytest.mark.parametrize("root_rule", ["puct", "gumbel"])
@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_actions_that_are_not_legal_get_no_node_and_are_never_chosen(method, root_rule):
    """Action 1 is not legal anywhere and the prior puts 0.97 on it: no edge 1 is expanded, no
    prior mass stays on it, and the decision is another action; with it legal, it is taken."""
    mdp = tree_mdp(actions=3, depth=4)
    mdp.reward[0, 1] = 10.0  # action 1 at the root is worth a lot
    allowed = torch.ones_like(mdp.allowed)
    allowed[:, 1] = False
    masked = TableMDP(mdp.next_state, mdp.reward, mdp.terminal, allowed)

    def peaked(observation: torch.Tensor) -> torch.Tensor:
        prior = torch.tensor([0.015, 0.97, 0.015], dtype=observation.dtype)
        return prior.expand(*observation.shape[:-1], 3)

    config = SearchConfig(simulations=30, parallel=4, max_depth=4, root=root_rule)
    for model, takes_it in ((masked, False), (mdp, True)):
        result = run(model, model.root([0]), config, peaked, zero_value, method=method)
        tree = result.tree
        size = int(tree.n_nodes[0])
        expanded_one = (tree.action[0, 1:size] == 1).any()
        assert bool(expanded_one) == takes_it
        if method == "bida":  # its reward makes BIDA take action 1 when it may
            assert (int(result.action) == 1) == takes_it
        if not takes_it:
            assert int(result.action) != 1
            assert float(tree.prior[0, :size, 1].abs().max()) == 0.0


def test_a_node_whose_legal_edges_are_solved_is_solved():
    """Action 1 is not legal: the 7 legal nodes of a depth-2 tree solve the root, and the search
    stops there with most of its budget left."""
    mdp = tree_mdp(actions=3, depth=2)
    allowed = torch.ones_like(mdp.allowed)
    allowed[:, 1] = False
    masked = TableMDP(mdp.next_state, mdp.reward, mdp.terminal, allowed)
    for method in ("bida", "mcts"):
        config = SearchConfig(simulations=50, parallel=4, max_depth=4, rollout_horizon=0)
        tree = run(
            masked, masked.root([0]), config, uniform_prior(3), zero_value, method=method
        ).tree
        assert bool(tree.solved[0, 0]) and int(tree.n_nodes[0]) == 7, method


def win_beside_a_sink_mdp() -> TableMDP:
    """Root action 0 leads to a node where action 0 wins at once (+10, terminal) and actions 1-2
    enter an endless sink (-0.1 a step); root actions 1-2 enter an endless plain paying +0.3 a
    step. Q*: 9.5 for root action 0; within the depth limit the plain returns at most 1.8."""
    next_state = torch.tensor([[1, 2, 2], [3, 4, 4], [5, 5, 5], [3, 3, 3], [4, 4, 4], [5, 5, 5]])
    reward = torch.tensor(
        [[0.0] * 3, [10.0, -0.1, -0.1], [0.3] * 3, [0.0] * 3, [-0.1] * 3, [0.3] * 3],
        dtype=torch.float64,
    )
    terminal = torch.tensor([False, False, False, True, False, False])
    return TableMDP(next_state, reward, terminal)


@pytest.mark.parametrize("root_rule", ["gumbel", "puct"])
@pytest.mark.parametrize("parallel", [1, 16])
def test_a_known_win_below_an_edge_bounds_its_q_from_below(root_rule, parallel):
    """The win is solved after one visit and walkers never enter it again, so the returns
    through its parent come from the sink: their mean falls below the plain's. A path the tree
    holds is one the deterministic model can take, so the edge's Q is at least that path's
    return (gamma x 10), and the search takes the win."""
    mdp, gamma = win_beside_a_sink_mdp(), 0.95
    config = SearchConfig(
        simulations=100, parallel=parallel, max_depth=7, gamma=gamma, root=root_rule
    )
    result = run(mdp, mdp.root([0]), config, uniform_prior(3), zero_value)
    tree = result.tree
    below = int(tree.children[0, 0, 0])
    assert bool(tree.solved[0, int(tree.children[0, below, 0])])  # the win, solved
    assert int(tree.child_visits[0, below, 1:].sum()) > 10  # the sink explored beside it
    assert float(tree.child_q[0, 0, 0]) >= gamma * 10.0 - 1e-9
    assert int(result.action) == 0


def test_the_models_legal_actions_drop_what_would_repeat_idle():
    """Highway: at the left edge LANE_LEFT is IDLE again, at the top target speed FASTER is;
    the T: at the lowest target speed SLOWER is."""
    world = HighwayWorld(HighwayConfig(vehicles_count=2), batch=2, seed=0)
    world.reset()
    s = world.state
    s["target_lane"][:, 0] = torch.tensor([0, 2])
    top = world.target_speeds.numel() - 1
    s["speed"][:, 0] = world.target_speeds[torch.tensor([top, 2])]
    s["speed_index"] = torch.tensor([top, 2])
    s["target_speed"][:, 0] = world.target_speeds[s["speed_index"]]
    model = HighwayModel(world, dt=0.125)
    root = model.root(world)
    legal = model.legal(root.context, root.state[:, None])[:, 0]
    assert legal.tolist() == [[False, True, True, False, True], [True, True, True, True, True]]
    junction_world = junction_scene(sv_x=-150.0)
    js = junction_world.state
    js["speed"][:, 0] = junction_world.target_speeds[0]
    js["speed_index"] = torch.zeros_like(js["speed_index"])
    js["target_speed"][:, 0] = junction_world.target_speeds[0]
    t_model = IntersectionModel(junction_world, dt=0.125)
    t_root = t_model.root(junction_world)
    legal = t_model.legal(t_root.context, t_root.state[:, None])[0, 0]
    assert legal.tolist() == [False, True, True]


def test_the_halving_plan_narrows_to_two_within_the_budget():
    plan = halving_plan(4, 100)
    assert len(plan) == 100 and plan[0] == 4 and plan[-1] == 2
    assert plan == sorted(plan, reverse=True)
    assert halving_plan(1, 5) == [1] * 5


def walkers_one_by_one(root: GumbelRoot, score, visits, capacity, width: int):
    """The Gumbel root's rule for a wave's walkers as its definition reads: walker after walker,
    the least visited of the actions standing after the visits so far, ties by score, among
    those whose subtree has room left for one more walker of the wave."""
    visits, taken = visits.clone(), torch.zeros_like(capacity)
    rows = torch.arange(visits.shape[0])
    low = torch.full_like(score, float("-inf"))
    ranked = torch.where(root.considered, score, low).argsort(dim=-1, descending=True, stable=True)
    place = ranked.argsort(-1)
    chosen, found = [], []
    for _ in range(width):
        eligible = root.considered & (place < root._standing(visits)) & (taken < capacity)
        fewest = torch.where(eligible, visits, torch.full_like(visits, float("inf")))
        least = eligible & (fewest == fewest.amin(-1, keepdim=True))
        action = torch.where(least, score, low).argmax(-1)
        ok = eligible.any(-1)
        visits[rows, action] += ok.to(visits.dtype)
        taken[rows, action] += ok.to(taken.dtype)
        chosen.append(torch.where(ok, action, 0))
        found.append(ok)
    return torch.stack(chosen, -1), torch.stack(found, -1)


@pytest.mark.parametrize("actions", [3, 5, 16])
def test_the_gumbel_roots_wave_equals_its_walkers_one_by_one(actions):
    """Waves that cross phases of the halving plan, fill their actions' subtrees (unexpanded
    ones take one walker), and tie."""
    g = torch.Generator().manual_seed(actions)
    b, width, simulations = 400, 16, 100
    prior = torch.rand(b, actions, generator=g, dtype=torch.float64).softmax(-1)
    legal = torch.rand(b, actions, generator=g) < 0.8
    legal[:, 0] = True
    settings = GumbelSettings(16, 1.0, 50.0, 0.1, 0.05)
    root = GumbelRoot(settings, torch.arange(b), prior, legal, simulations)
    unexpanded = torch.rand(b, actions, generator=g) < 0.5
    visits = torch.randint(0, 25, (b, actions), generator=g).to(torch.float64)
    visits = torch.where(unexpanded, 0.0, visits)
    score = torch.randint(0, 4, (b, actions), generator=g).to(torch.float64)  # ties
    room = torch.randint(2, 12, (b, actions), generator=g)  # expanded: their subtrees' room
    capacity = torch.where(unexpanded, 1, room)
    chosen, found = root.select(score, visits, capacity, width)
    expected, expected_found = walkers_one_by_one(root, score, visits, capacity, width)
    assert torch.equal(found, expected_found) and torch.equal(chosen, expected)
    step = (visits.sum(-1).long()[:, None] + torch.arange(width)).clamp(max=simulations - 1)
    sizes = root.plan.gather(1, step)
    assert (sizes[:, 0] != sizes[:, -1]).sum() > 20  # waves that cross a phase of the plan
    assert (~found).any(-1).sum() > 20 and found.all(-1).sum() > 20


# --- the scenario models -----------------------------------------------------------------------
def nets(model, root: Root, seed: int = 0):
    """Untrained policy and value networks of the default shape, as the TorchRL modules of
    ``load_agent`` queried through the search's adapters."""
    torch.manual_seed(seed)
    obs_shape = tuple(model.observe(root.context, root.state[:, None]).shape[2:])
    spec = NetworkSpec(obs_shape, model.n_actions, (256, 256))
    agent = Agent.from_networks(PolicyNet(spec).eval(), StateValueNet(spec).eval())
    return module_prior(agent.actor), module_value(agent.value)


def moved_by_constant_velocity(world, t: float) -> None:
    """Every road user but the ego (and pedestrians) moved t seconds at constant velocity."""
    s = world.state
    prefixes = ["", "walk_"] if "walk_x" in s.keys() else [""]
    for prefix in prefixes:
        speed = s[f"{prefix}speed" if not prefix else "walk_v"]
        heading = s[f"{prefix}heading"]
        sl = slice(1, None) if not prefix else slice(None)
        s[f"{prefix}x"][:, sl] += (speed * torch.cos(heading) * t)[:, sl]
        s[f"{prefix}y"][:, sl] += (speed * torch.sin(heading) * t)[:, sl]


SCENES = {
    "highway": (HighwayWorld, HighwayModel, HighwayConfig(vehicles_count=6), [LANE_LEFT, IDLE]),
    "intersection": (
        IntersectionWorld,
        IntersectionModel,
        IntersectionConfig(),
        [junction.FASTER, junction.SLOWER],
    ),
}


@pytest.mark.parametrize("scenario", SCENES)
def test_at_the_world_step_the_model_moves_the_ego_as_the_world(scenario):
    """With dt the world's own step the ego's equations are the world's: same ego after each
    of three decisions, and the input state is left as it was."""
    world_class, model_class, params, actions = SCENES[scenario]
    world = world_class(params, batch=2, seed=3)
    model = model_class(world, dt=1.0 / params.simulation_frequency)
    root = model.root(world)
    state, action = root.state[:, None], torch.tensor(actions)
    for _ in range(3):
        out = model.step(root.context, state, action[:, None])
        assert not world.step(action)["terminated"].any()
        for key in ("x", "y", "heading", "speed"):
            assert torch.allclose(out.state[key][:, 0], world.state[key][:, 0], atol=1e-4), key
        state = out.state
    assert torch.equal(root.state["x"], model.root(world_class(params, 2, seed=3)).state["x"])
    assert out.reward.shape == out.terminal.shape == (2, 1)


@pytest.mark.parametrize("scenario", SCENES)
def test_the_others_keep_their_velocity_in_the_models_observation(scenario):
    """The observation of a node 1.5 s below the root is the world's observation of the scene
    with the ego there and everyone else moved 1.5 s at constant velocity."""
    world_class, model_class, params, actions = SCENES[scenario]
    world = world_class(params, batch=2, seed=4)
    model = model_class(world, dt=0.125)
    root = model.root(world)
    state = root.state[:, None]
    for _ in range(3):
        state = model.step(root.context, state, torch.tensor(actions)[:, None]).state
    assert torch.allclose(state["time"], torch.full_like(state["time"], 1.5))
    observation = model.observe(root.context, state)
    moved_by_constant_velocity(world, 1.5)
    for key in ("x", "y", "heading", "speed"):
        world.state[key][:, 0] = state[key][:, 0]
    world.positions_changed()
    assert observation.shape == (2, 1, params.observed_objects + 1, len(FEATURES))
    assert torch.allclose(observation[:, 0], world.observe(), atol=1e-5)


def test_highway_lane_change_and_speed_meta_actions_set_the_ego_targets():
    params = HighwayConfig(vehicles_count=5)
    world = HighwayWorld(params, batch=2, seed=3)
    model = HighwayModel(world, dt=0.125)
    root = model.root(world)
    out = model.step(root.context, root.state[:, None], torch.tensor([[LANE_LEFT], [SLOWER]]))
    lane = root.state["target_lane"]
    assert int(out.state["target_lane"][0, 0]) == max(int(lane[0]) - 1, 0)
    assert int(out.state["target_lane"][1, 0]) == int(lane[1])
    assert float(out.state["target_speed"][1, 0]) < float(root.state["target_speed"][1])


def junction_scene(sv_x: float, sv_speed: float = 12.0) -> IntersectionWorld:
    """The ego 8 m before the side road's mouth at 20 km/h; one eastbound vehicle at x = sv_x
    on the lane the ego's left turn crosses (from sv_x = -30 at 12 m/s it reaches the ego's path
    when the ego does under IDLE or FASTER); pedestrians far away."""
    world = IntersectionWorld(IntersectionConfig(vehicles_count=1), batch=1)
    s = world.state
    s["y"][0, 0] = 17.5
    s["x"][0, 1], s["y"][0, 1], s["heading"][0, 1] = sv_x, 1.75, 0.0
    s["speed"][0, 1] = sv_speed
    s["present"][0, 1] = True
    for key, value in (("walk_x", 1e4), ("walk_y", 1e4), ("walk_v", 0.0)):
        s[key] = torch.full_like(s[key], value)
    return world


def test_crossing_the_oncoming_vehicle_is_a_terminal_collision():
    world = junction_scene(sv_x=-30.0)
    model = IntersectionModel(world, dt=0.125)
    root = model.root(world)
    state, crashed = root.state[:, None], []
    for _ in range(6):
        out = model.step(root.context, state, torch.tensor([[junction.FASTER]]))
        crashed.append(bool(out.terminal))
        state = out.state
        if crashed[-1]:
            break
    assert crashed[-1] and not any(crashed[:-1])
    assert float(out.reward) < world.p.reward.collision_value * world.p.reward.success + 1
    free = model.root(junction_scene(sv_x=-150.0))
    state = free.state[:, None]
    for _ in range(6):
        out = model.step(free.context, state, torch.tensor([[junction.FASTER]]))
        assert not bool(out.terminal)
        state = out.state


@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_an_oncoming_vehicle_keeps_both_searches_from_speeding_into_its_path(method):
    """bida with untrained networks, mcts with rollouts: the first decision is not FASTER, which
    collides, and the search values FASTER below the action it takes (without the collision
    FASTER would be worth more: it is the efficient one); closed loop in the world (the vehicle
    has priority and keeps going) the ego does not collide in the next 3 s."""
    world = junction_scene(sv_x=-30.0)
    config = SearchConfig(rollout_horizon=2)
    model = IntersectionModel(world, dt=config.model_dt)
    prior, value = nets(model, model.root(world))
    first = run(model, model.root(world), config, prior, value, method=method)
    q = first.tree.child_q[0, 0]
    assert int(first.action) != junction.FASTER
    assert q[junction.FASTER] < q[int(first.action)]
    for decision in range(6):
        action = run(model, model.root(world), config, prior, value, decision, method).action
        out = world.step(action)
        assert not bool(out["crashed"][0]), f"collision at decision {decision}"


@pytest.mark.parametrize("root_rule", ["puct", "gumbel"])
@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_batched_search_equals_single_root_searches(method, root_rule):
    params = HighwayConfig(vehicles_count=6)
    world = HighwayWorld(params, batch=3, seed=1)
    model = HighwayModel(world, dt=0.125)
    config = SearchConfig(
        simulations=25, parallel=4, max_depth=4, rollout_horizon=2, root=root_rule
    )
    root = model.root(world)
    prior, value = nets(model, root)
    seeds = torch.tensor([11, 12, 13])
    batched = run(model, root, config, prior, value, seed=seeds, method=method)
    for i in range(3):
        single = run(model, model.root(world, i), config, prior, value, seeds[i : i + 1], method)
        assert torch.equal(single.action, batched.action[i : i + 1])
        for key in ("parent", "action", "child_visits", "n_nodes"):
            assert torch.equal(getattr(single.tree, key)[0], getattr(batched.tree, key)[i]), key
        assert torch.allclose(single.tree.child_q[0], batched.tree.child_q[i], atol=1e-5)
        assert torch.allclose(single.tree.states["x"][0], batched.tree.states["x"][i], atol=1e-5)


def test_a_compiled_search_decides_as_the_eager_one():
    """``search.compile``: the compiled model step, legal actions and selection give the eager
    trees (shapes from one state to a wave of every root; Q to float rounding)."""
    world = HighwayWorld(HighwayConfig(), batch=3, seed=4)
    eager_model = make_model(world, 0.125, Prediction.cv, MODEL.lane_change_max_braking)
    root = eager_model.root(world)
    prior, value = nets(eager_model, root)
    seeds = torch.tensor([5, 6, 7])
    config = SearchConfig(model="cv")
    eager = run(eager_model, root, config, prior, value, seed=seeds)
    compiled_model = make_model(
        world, 0.125, Prediction.cv, MODEL.lane_change_max_braking, compiled=True
    )
    compiled = run(compiled_model, root, replace(config, compile=True), prior, value, seeds)
    assert hasattr(compiled_model.step, "_torchdynamo_orig_callable")  # a compiled wrapper
    assert int(eager.tree.n_nodes.min()) == config.simulations + 1
    assert torch.equal(compiled.action, eager.action)
    for key in ("parent", "action", "child_visits", "n_nodes"):
        assert torch.equal(getattr(compiled.tree, key), getattr(eager.tree, key)), key
    assert torch.allclose(compiled.tree.child_q, eager.tree.child_q, atol=1e-4)


def blocked_scene() -> tuple[HighwayConfig, HighwayWorld]:
    """Ego on lane 2 at 30 m/s; a vehicle stands in its lane 55 m ahead; another drives beside
    it on lane 1 at the same speed (a change to the left collides); lanes 3-4 are free."""
    params = HighwayConfig(vehicles_count=2, sv_model="idm")
    world = HighwayWorld(params, batch=1)
    s, w = world.state, params.lane_width
    lanes = torch.tensor([[2, 2, 1]])
    s["lane"], s["target_lane"] = lanes, lanes.clone()
    s["x"] = torch.tensor([[300.0, 355.0, 300.0]])
    s["y"] = lanes * w * 1.0
    s["heading"] = torch.zeros(1, 3)
    s["speed"] = torch.tensor([[30.0, 0.0, 30.0]])
    s["target_speed"] = s["speed"].clone()
    s["speed_index"] = world._speed_index(s["speed"][:, 0])
    s["target_speed"][:, 0] = world.target_speeds[s["speed_index"]]
    s["task_lane"] = torch.tensor([0])
    return params, world


@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_a_standing_leader_makes_both_searches_change_right_or_brake(method):
    """bida with untrained networks (prior and value of the default shape); mcts with
    rollouts. The first decision avoids the leader, and closed loop in the world (IDM
    traffic) the ego does not collide in the 2 s it would take to reach it."""
    params, world = blocked_scene()
    config = SearchConfig(simulations=40, rollout_horizon=2)
    model = HighwayModel(world, dt=config.model_dt)
    prior, value = nets(model, model.root(world))
    first = run(model, model.root(world), config, prior, value, method=method).action
    assert int(first) in (LANE_RIGHT, SLOWER)
    for decision in range(4):
        action = run(model, model.root(world), config, prior, value, decision, method).action
        out = world.step(action)
        assert not bool(out["crashed"][0]), f"collision at decision {decision}"


def test_export_holds_one_decision_tree():
    params = HighwayConfig(vehicles_count=4)
    world = HighwayWorld(params, batch=2, seed=5)
    model = HighwayModel(world, dt=0.125)
    config = SearchConfig(simulations=12)
    root = model.root(world)
    result = run(model, root, config, *nets(model, root))
    tree = result.tree.export(result.action)
    assert torch.equal(tree["chosen"], result.action)
    assert tree["states"].batch_size == torch.Size([2, config.simulations + 1])
    valid = tree["valid"]
    assert torch.equal(valid.sum(-1), result.tree.n_nodes)
    assert (tree["parent"][:, 1:][valid[:, 1:]] >= 0).all() and (tree["parent"][:, 0] == -1).all()
    assert float(tree["child_visits"][:, 0].sum()) == 2 * config.simulations
    assert torch.allclose(tree["prior"][:, 0].sum(-1), torch.ones(2))


def test_the_composed_config_builds_the_dataclass_and_bad_values_name_their_key():
    assert OmegaConf.to_object(compose().search) == SearchConfig()
    with pytest.raises(ConfigError, match="simulations"):
        SearchConfig(simulations=0)
    with pytest.raises(ConfigError, match="parallel"):
        SearchConfig(parallel=0)
    with pytest.raises(ConfigError, match="search.decision"):
        compose(["search.decision=best"])
    world = HighwayWorld(HighwayConfig(vehicles_count=1), batch=1)
    with pytest.raises(ConfigError, match="model_dt"):
        HighwayModel(world, dt=0.3)
    with pytest.raises(ConfigError, match="model_dt"):
        HighwayModel(world, dt=1.0)
