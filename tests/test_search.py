"""The batched tree search: hand-built tensor MDPs with known values, and the highway model."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from bida.envs.highway import HighwayConfig
from bida.envs.observation import FEATURES
from bida.envs.world.highway import IDLE, LANE_LEFT, LANE_RIGHT, SLOWER, HighwayWorld
from bida.errors import ConfigError
from bida.rl.agent import PolicyNet, StateValueNet
from bida.rl.networks import NetworkSpec
from bida.search import HighwayModel, SearchConfig, Step, search

CONF = Path(__file__).resolve().parents[1] / "conf" / "search" / "default.yaml"


class TableMDP:
    """A deterministic MDP given as tables: ``next_state[s, a]``, ``reward[s, a]``,
    ``terminal[s]``; the observation is the one-hot state, so a value / prior function is a
    table lookup ``observation @ table``."""

    def __init__(self, next_state: torch.Tensor, reward: torch.Tensor, terminal: torch.Tensor):
        self.next_state, self.reward, self.terminal = next_state, reward, terminal
        self.n_states, self.n_actions = next_state.shape

    def root(self, states: list[int]) -> TensorDict:
        return TensorDict({"s": torch.tensor(states)}, batch_size=[len(states)])

    def observe(self, state: TensorDict) -> torch.Tensor:
        return torch.nn.functional.one_hot(state["s"], self.n_states).double()

    def step(self, state: TensorDict, action: torch.Tensor) -> Step:
        s, nxt = state["s"], self.next_state[state["s"], action]
        out = TensorDict({"s": nxt}, batch_size=state.batch_size)
        return Step(out, self.reward[s, action], self.terminal[nxt], self.observe(out))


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


def zero_value(observation: torch.Tensor) -> torch.Tensor:
    return torch.zeros(observation.shape[0], dtype=observation.dtype)


def uniform_prior(actions: int):
    return lambda observation: torch.full((observation.shape[0], actions), 1.0 / actions)


@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_root_q_converges_to_the_optimal_values(method):
    """Q is a mean of returns of real paths (rewards >= 0, leaf value 0): a lower bound of Q*
    that rises to it as the search settles on the best path, first for the best action."""
    mdp = tree_mdp(actions=3, depth=3)
    gamma = 0.9
    truth = optimal_root_q(mdp, gamma)
    best = int(truth.argmax())
    errors = []
    for budget in (100, 1000, 2000):
        config = SearchConfig(method=method, simulations=budget, max_depth=3, gamma=gamma)
        result = search(mdp, mdp.root([0]), config, uniform_prior(3), zero_value)
        q, visited = result.tree.q[0, 0], result.tree.child_visits[0, 0] > 0
        assert (q[visited] <= truth[visited] + 1e-9).all()
        errors.append(float(truth[best] - q[best]))
        assert int(result.action) == best
    assert errors[2] < errors[1] < errors[0]
    assert errors[2] < 0.15 * truth[best]


def test_perfect_value_depth_one_picks_the_optimal_action():
    # greedy on the immediate reward picks action 0; with V* action 1 is best; the prior leans
    # to action 0
    gamma = 0.9
    reward = torch.tensor([[1.0, 0.2, 0.5, 0.0]] + [[0.0] * 4] * 4, dtype=torch.float64)
    next_state = torch.tensor([[1, 2, 3, 4]] + [[0] * 4] * 4)
    mdp = TableMDP(next_state, reward, torch.zeros(5, dtype=torch.bool))
    v_star = torch.tensor([0.0, 0.0, 2.0, 0.4, 1.2], dtype=torch.float64)
    prior_table = torch.tensor([[0.4, 0.2, 0.2, 0.2]] * 5, dtype=torch.float64)
    config = SearchConfig(simulations=20, max_depth=1, gamma=gamma)
    result = search(mdp, mdp.root([0]), config, lambda o: o @ prior_table, lambda o: o @ v_star)
    q, visits = result.tree.q[0, 0], result.tree.child_visits[0, 0]
    expected = reward[0] + gamma * v_star[1:]
    assert int(result.action) == 1 == int(expected.argmax())
    visited = visits > 0
    assert visited[1] and torch.allclose(q[visited], expected[visited].float(), atol=1e-6)
    assert int(result.tree.level.amax()) == 1
    assert float(visits.sum()) == config.simulations


def test_terminal_leaves_back_up_zero_not_the_value_function():
    # action 0 ends the episode (reward -1); the value function says 100 everywhere, which is
    # exact in state 2 (reward 10 forever at gamma 0.9)
    reward = torch.tensor([[-1.0, 0.5], [0.0, 0.0], [10.0, 10.0]], dtype=torch.float64)
    next_state = torch.tensor([[1, 2], [1, 1], [2, 2]])
    mdp = TableMDP(next_state, reward, torch.tensor([False, True, False]))
    gamma = 0.9
    config = SearchConfig(simulations=30, max_depth=4, gamma=gamma, c=50.0)
    hundred = lambda o: torch.full((o.shape[0],), 100.0, dtype=o.dtype)  # noqa: E731
    tree = search(mdp, mdp.root([0]), config, uniform_prior(2), hundred).tree
    assert float(tree.child_visits[0, 0, 0]) > 1  # the terminal edge was backed up repeatedly
    assert float(tree.q[0, 0, 0]) == -1.0
    assert float(tree.q[0, 0, 1]) == pytest.approx(0.5 + gamma * 100.0, rel=1e-6)
    size = int(tree.n_nodes[0])
    terminal_nodes = tree.terminal[0, :size]
    assert terminal_nodes.any() and (tree.value[0, :size][terminal_nodes] == 0).all()
    parents = tree.parent[0, 1:size]
    assert not tree.terminal[0, parents].any()  # nothing is expanded below a terminal node


# --- the highway model -------------------------------------------------------------------------
def highway_nets(params: HighwayConfig, model: HighwayModel, root: TensorDict, seed: int = 0):
    """Untrained policy and value networks of the default shape (real modules)."""
    torch.manual_seed(seed)
    obs_shape = tuple(model.observe(root).shape[1:])
    spec = NetworkSpec(obs_shape, model.n_actions, (256, 256))
    return PolicyNet(spec).eval(), StateValueNet(spec).eval()


def test_highway_model_steps_the_ego_and_keeps_the_others_at_constant_velocity():
    params = HighwayConfig(vehicles_count=5)
    world = HighwayWorld(params, batch=2, seed=3)
    model = HighwayModel(params, dt=0.1)
    root = model.root(world)
    out = model.step(root, torch.tensor([LANE_LEFT, IDLE]))
    interval = 1.0 / params.policy_frequency
    s0, s1 = root, out.state
    expected_x = s0["x"][:, 1:] + s0["speed"][:, 1:] * torch.cos(s0["heading"][:, 1:]) * interval
    assert torch.allclose(s1["x"][:, 1:], expected_x, atol=1e-3)
    assert torch.equal(s1["speed"][:, 1:], s0["speed"][:, 1:])
    assert int(s1["target_lane"][0, 0]) == max(int(s0["target_lane"][0, 0]) - 1, 0)
    assert out.observation.shape == (2, params.observed_objects + 1, len(FEATURES))
    assert torch.equal(root["x"], model.root(world)["x"])  # the input was not modified
    assert out.reward.shape == out.terminal.shape == (2,)


@pytest.mark.parametrize("method", ["bida", "mcts"])
def test_batched_search_equals_single_root_searches(method):
    params = HighwayConfig(vehicles_count=6)
    world = HighwayWorld(params, batch=3, seed=1)
    model = HighwayModel(params, dt=0.1)
    config = SearchConfig(method=method, simulations=25, max_depth=4, rollout_horizon=2)
    root = model.root(world)
    prior, value = highway_nets(params, model, root)
    seeds = torch.tensor([11, 12, 13])
    batched = search(model, root, config, prior, value, seed=seeds)
    for i in range(3):
        single = search(model, root[i : i + 1], config, prior, value, seed=seeds[i : i + 1])
        assert torch.equal(single.action, batched.action[i : i + 1])
        for key in ("parent", "action", "child_visits", "n_nodes"):
            assert torch.equal(getattr(single.tree, key)[0], getattr(batched.tree, key)[i]), key
        assert torch.allclose(single.tree.q[0], batched.tree.q[i], atol=1e-5)
        assert torch.allclose(single.tree.states["x"][0], batched.tree.states["x"][i], atol=1e-5)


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
    config = replace(SearchConfig(), method=method, simulations=40, rollout_horizon=2)
    model = HighwayModel(params, dt=config.model_dt)
    prior, value = highway_nets(params, model, model.root(world))
    first = search(model, model.root(world), config, prior, value).action
    assert int(first) in (LANE_RIGHT, SLOWER)
    for decision in range(4):
        action = search(model, model.root(world), config, prior, value, seed=decision).action
        out = world.step(action)
        assert not bool(out["crashed"][0]), f"collision at decision {decision}"


def test_export_holds_one_decision_tree():
    params = HighwayConfig(vehicles_count=4)
    world = HighwayWorld(params, batch=2, seed=5)
    model = HighwayModel(params, dt=0.1)
    config = SearchConfig(simulations=12)
    root = model.root(world)
    result = search(model, root, config, *highway_nets(params, model, root))
    tree = result.tree.export(result.action)
    assert torch.equal(tree["chosen"], result.action)
    assert tree["states"].batch_size == torch.Size([2, config.simulations + 1])
    valid = tree["valid"]
    assert torch.equal(valid.sum(-1), result.tree.n_nodes)
    assert (tree["parent"][:, 1:][valid[:, 1:]] >= 0).all() and (tree["parent"][:, 0] == -1).all()
    assert float(tree["child_visits"][:, 0].sum()) == 2 * config.simulations
    assert torch.allclose(tree["prior"][:, 0].sum(-1), torch.ones(2))


def test_config_file_builds_the_dataclass_and_bad_values_name_their_key():
    cfg = SearchConfig(**OmegaConf.to_container(OmegaConf.load(CONF)))
    assert cfg == SearchConfig()
    with pytest.raises(ConfigError, match="simulations"):
        SearchConfig(simulations=0)
    with pytest.raises(ConfigError, match="decision"):
        SearchConfig(decision="best")
    with pytest.raises(ConfigError, match="model_dt"):
        HighwayModel(HighwayConfig(vehicles_count=1), dt=0.3)
    with pytest.raises(ConfigError, match="model_dt"):
        HighwayModel(HighwayConfig(vehicles_count=1), dt=1 / 3)
