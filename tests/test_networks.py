"""The networks' torsos (``algo.network``): what ego attention must not depend on."""

from __future__ import annotations

import pytest
import torch

from bida.rl.networks import Network, NetworkSpec, observation_network


def observation(batch: int, rows: int, present: int) -> torch.Tensor:
    """Random observations ``[batch, rows, 8]``: the ego and `present` road users, then absent
    (all-zero) rows."""
    obs = torch.randn(batch, rows, 8)
    obs[..., 0] = 1.0
    obs[:, present + 1 :] = 0.0
    return obs


def test_ego_attention_sees_road_users_not_rows():
    torch.manual_seed(0)
    net = observation_network(NetworkSpec((11, 8), 3, (64, 64), Network.attention), 3)
    obs = observation(5, 11, present=6)
    shuffled = obs.clone()
    order = torch.randperm(10) + 1
    shuffled[:, 1:] = obs[:, order]  # the same road users in other rows
    torch.testing.assert_close(net(shuffled), net(obs))
    moved = obs.clone()
    moved[:, 8:, 1:] = torch.randn(5, 3, 7)  # absent rows (presence 0) with other values
    torch.testing.assert_close(net(moved), net(obs))
    other = obs.clone()
    other[:, 3, 1:] += 1.0  # a present road user moved
    assert not torch.allclose(net(other), net(obs))


def test_the_mlp_depends_on_the_row_order():
    torch.manual_seed(0)
    net = observation_network(NetworkSpec((11, 8), 3, (64, 64), Network.mlp), 3)
    obs = observation(5, 11, present=6)
    swapped = obs.clone()
    swapped[:, [1, 2]] = obs[:, [2, 1]]
    assert not torch.allclose(net(swapped), net(obs))


def test_attention_heads_must_divide_the_size():
    with pytest.raises(ValueError, match="attention_size"):
        observation_network(NetworkSpec((11, 8), 3, (64,), Network.attention, 30, 4), 3)
