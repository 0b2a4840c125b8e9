"""The search's settings, each default and its meaning in one place, checked on creation."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum, auto

from bida.envs.core.vehicle import MODEL
from bida.errors import choice, require

DEFAULT_GAMMA = 0.95
"""the discount without networks that say theirs (SAC's default, the shipped networks')"""

MAX_SIMULATIONS = 10_000
"""the largest budget per decision: a tree of this many nodes per scene is allocated up front"""


class Decision(StrEnum):
    """How the root's child is chosen after the simulations."""

    visits = auto()
    """the most visited, ties broken by Q"""
    q = auto()
    """the highest Q among the visited"""


class RootRule(StrEnum):
    """How the root spends its simulations and picks the decision."""

    puct = auto()
    """the paper's eq. 10-11 at every node; the decision by ``decision``"""
    gumbel = auto()
    """Gumbel MuZero: Gumbel-top-k and sequential halving at the root, deterministic
    selection below it on completed Q, the decision among the last actions standing"""


class Prediction(StrEnum):
    """How the transition model predicts the road users other than the ego."""

    cv = auto()
    """the paper's eq. 13: they keep their velocity"""
    interactive = auto()
    """they react to the ego (IDM, the T's priority rule, crosswalks), from what it observes"""


@dataclass
class SearchConfig:
    """Budget, tree shape, selection constants and the decision rule of one search (paper
    Sec. II-B, Algorithm 1). Whether it is BIDA's or plain MCTS is the root config's ``method``,
    which :func:`bida.search.search` takes on its own. A wave deepens each tree by one level at
    most, so a tree is at most ``simulations / parallel`` deep."""

    simulations: int = 100
    """budget: simulations (= new nodes at most) per decision"""
    parallel: int = 16
    """wave size: simulations per root run at once, spread by virtual visits (1: sequential)"""
    max_depth: int = 8
    """deepest node, in decisions below the root (0.5 s each at 2 Hz)"""
    c: float = 1.5
    """eq. 10: weight of the prior-scaled exploration term (bida)"""
    ucb_c: float = 1.414
    """UCB1's exploration constant (mcts)"""
    gamma: float | None = None
    """discount; null: the one the value network was trained with (its checkpoint's
    ``gamma``: PPO / TRPO 0.99, SAC 0.95), else DEFAULT_GAMMA (mcts, older checkpoints)"""
    rollout_horizon: int = 4
    """mcts: random-action decisions simulated after a new leaf (no bootstrap)"""
    normalize_q: bool = True
    """selection sees Q min-max normalised over the root's tree (MuZero style)"""
    decision: Decision = Decision.visits
    """the root's chosen child: visits (most visited, ties by Q) or q (highest Q)"""
    model: Prediction = Prediction.interactive
    """transition model: interactive (others react) or cv (the paper's constant velocity);
    interactive by default: on development seeds 100000-100199 (decision level, 200 episodes)
    BIDA collided 8 times at the T (8 SVs) against cv's 23 (paired sign test p = 0.003) with 96
    against 86 successes, and alike on the highway (20 SVs: 1 and 1 collisions, 196 and 195
    successes), at 1.2-1.9x the decision time (docs/results.md)"""
    safe_lane_changes: bool = True
    """highway: the search considers a lane change only where MOBIL's safety criterion admits
    it on the model's prediction (the new follower would brake no harder than highway-env's
    ``LANE_CHANGE_MAX_BRAKING_IMPOSED``, 2 m/s^2, behind the ego), as the rule driver and the
    world's vehicles do; BIDA's shipped networks for it were trained with
    ``env.ego_safe_lane_changes=true``. On by default: on development seeds 100000-100099
    (highway, 10 / 20 / 30 SVs, 100 episodes each) BIDA's invasive actions fell from 83 / 132 /
    148 to 4 / 14 / 18, below the rule driver's 12 / 40 / 43, with no collision and 92 / 64 /
    37 successes against its 95 / 47 / 15 (docs/results.md); false: the paper's search, which
    finishes more lane changes and cuts in"""
    max_braking_imposed: float | None = None
    """safe_lane_changes' b_safe [m/s^2]; null: highway-env's"""
    model_dt: float = 0.125
    """transition model's ego integration step [s]; divides 1 / policy_frequency"""
    root: RootRule = RootRule.gumbel
    """gumbel (Danihelka et al. 2022: a root that can overrule the prior) or puct (the paper's);
    gumbel by default: on development seeds 1000-1059 BIDA succeeded in 45 / 60 highway and 11 / 60
    T episodes with it, 12 / 60 and 8 / 60 with puct (docs/benchmarks.md)"""
    considered: int = 16
    """gumbel: root actions sampled without replacement for sequential halving (at most all)"""
    gumbel_scale: float = 1.0
    """gumbel: scale of the Gumbel noise (0: the prior's top-k, deterministic)"""
    maxvisit_init: float = 50.0
    """gumbel: sigma(q) = (maxvisit_init + max N) * value_scale * q, q min-max rescaled"""
    value_scale: float = 0.1
    """gumbel: see maxvisit_init"""
    prior_mix: float = 0.05
    """gumbel: the root's logits are those of (1 - prior_mix) prior + prior_mix uniform over
    the legal actions, so that no prior is more certain than Q can overrule: the largest logit
    gap, ln((1 - e + e / A) / (e / A)), 4.1 for 3 actions and 4.6 for 5 at 0.05, stays below
    sigma's range (maxvisit_init + N) * value_scale >= 5. With the raw prior the search took a
    root action it had valued as a collision (Q -9.8 against 4.2) because the policy gave the
    safe one 1.7e-4 (8.4 nats below); 0 keeps the raw prior"""
    compile: bool = False
    """run the transition model's step and legal actions and the interior selection through
    torch.compile (:mod:`bida.search.compiled`): one-root decisions 1.3-2x faster on this CPU
    (searches over 256 roots 0.9-1.2x), the same trees to float rounding, after a one-time
    compile per process of ~10 s to ~5 min (the T's interactive model the longest;
    docs/benchmarks.md); off by default, for short runs and the tests"""

    def __post_init__(self) -> None:
        self.decision = choice(Decision, self.decision, "decision")
        self.root = choice(RootRule, self.root, "root")
        self.model = choice(Prediction, self.model, "model")
        require(self.considered >= 1, "considered", f"must be >= 1, got {self.considered}")
        require(self.gumbel_scale >= 0, "gumbel_scale", "must be >= 0")
        require(self.maxvisit_init >= 0 and self.value_scale > 0, "value_scale", "must be > 0")
        mix = self.prior_mix
        require(0.0 <= mix < 1.0, "prior_mix", f"must be in [0, 1), got {mix}")
        require(
            1 <= self.simulations <= MAX_SIMULATIONS,
            "simulations",
            f"must be in [1, {MAX_SIMULATIONS}] (trees are preallocated per scene), "
            f"got {self.simulations}",
        )
        require(self.parallel >= 1, "parallel", f"must be >= 1, got {self.parallel}")
        require(self.max_depth >= 1, "max_depth", f"must be >= 1, got {self.max_depth}")
        require(self.c >= 0, "c", f"must be >= 0, got {self.c}")
        require(self.ucb_c >= 0, "ucb_c", f"must be >= 0, got {self.ucb_c}")
        require(
            self.gamma is None or 0 <= self.gamma <= 1,
            "gamma",
            f"must be in [0, 1] or null, got {self.gamma}",
        )
        require(
            self.rollout_horizon >= 0,
            "rollout_horizon",
            f"must be >= 0, got {self.rollout_horizon}",
        )
        b_safe = self.max_braking_imposed
        require(b_safe is None or b_safe >= 0, "max_braking_imposed", "must be >= 0 or null")
        require(self.model_dt > 0, "model_dt", f"must be > 0, got {self.model_dt}")

    @property
    def lane_change_braking(self) -> float | None:
        """The braking [m/s^2] a lane change may impose on the new follower (None: any)."""
        if not self.safe_lane_changes:
            return None
        b_safe = self.max_braking_imposed
        return MODEL.lane_change_max_braking if b_safe is None else b_safe

    @property
    def discount(self) -> float:
        """The discount the search backs up with (see ``gamma``)."""
        return DEFAULT_GAMMA if self.gamma is None else self.gamma
