"""Invasive actions (the paper's Table IV): road users an ego manoeuvre forces to brake hard,
counted by one rule in both backends. The definition, frozen before any method was compared under
it (docs/scenarios.md, "Invasive actions"):

* **forced**: a vehicle within ``interaction_radius`` of the ego, faster than
  ``invasive_min_speed``, braking harder than ``invasive_decel`` because of the ego (the ego is
  its leader, in its lane or the lane it changes to, or it yields to the ego), or a pedestrian
  the ego holds back (it does not take its step because of the ego:
  ``Pedestrian.blockers_at``);
* **hysteresis**: a vehicle stays forced while its braking stays below ``invasive_release``
  and the ego is still the cause, so a braking that hovers at the threshold is one onset;
* **manoeuvres**: an ego manoeuvre lasts from one change of its manoeuvre key to the next (the
  target lane on the highway: a lane change; the lane of its route at the T: the approach, the
  turn, the exit); it is *recent* for ``manoeuvre_window`` seconds after it starts (the first
  manoeuvre, the one the episode starts in, never is);
* **once per (road user, manoeuvre)**: an onset counts only for a road user not yet counted in
  the current manoeuvre;
* **followers** (the ego is their leader, whether or not the priority rule also makes them
  yield to it, as it does a follower on the ego's lane) count only when an ego manoeuvre made
  them brake: the ego brakes (below ``invasive_release``), its manoeuvre is recent, or it is on
  the turn; and never while it gives way on its approach to the T's junction, where the law
  may make it stop. A follower closing on an ego that keeps its speed and its lane brakes by
  its own doing;
* nothing counts at the step the ego touches a road user: that is a collision;
* **category** at the onset: ``crosswalk`` (a pedestrian), ``junction`` (a vehicle yielding
  to the ego, or the ego on the turn or the exit), ``cut_in`` (a recent manoeuvre: on the
  highway, a lane change), else ``other`` (a follower of a braking ego).

The count of the earlier definition (every onset of a hard braking the ego causes, none
excluded) stays as the diagnostic ``hard_braking_onsets``.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from bida.envs.core.collision import PHASES

CATEGORIES = ("cut_in", "junction", "crosswalk", "other")
"""Categories of an invasive action, in the order of the counts ``[..., 4]``."""
KEYS = tuple(f"invasive_{name}" for name in CATEGORIES)
"""The per-category info keys and ``episodes.csv`` columns."""
JUNCTION_PHASES = (PHASES.index("arc"), PHASES.index("exit"))
GIVING_WAY_PHASES = (PHASES.index("approach"), PHASES.index("at_line"))


class Forcing(NamedTuple):
    """What each road user ``[..., M]`` does now, as the rule reads it."""

    hard: Tensor
    """forced now: a hard braking caused by the ego, or held back by the ego"""
    holding: Tensor
    """still forced if it was: braking below the release threshold, caused by the ego"""
    pedestrian: Tensor
    yielding: Tensor
    """a vehicle yielding to the ego that does not follow it"""
    follower: Tensor
    """a vehicle whose leader is the ego"""


class Ego(NamedTuple):
    """What the ego does now ``[...]``, as the rule reads it."""

    phase: Tensor
    """``collision.PHASES`` codes"""
    manoeuvre: Tensor
    """the manoeuvre counter (0: the one the episode starts in)"""
    recent: Tensor
    """its manoeuvre began within ``manoeuvre_window``"""
    braking: Tensor
    """its acceleration is below ``invasive_release``"""


def ego_now(phase: Tensor, manoeuvre: Tensor, since_start: Tensor, accel: Tensor, p) -> Ego:
    """The ego in `phase`, `since_start` seconds into its `manoeuvre`, accelerating at `accel`
    (``[...]`` each), under scenario config `p`."""
    recent = (manoeuvre > 0) & (since_start <= p.manoeuvre_window)
    return Ego(phase, manoeuvre, recent, accel < p.invasive_release)


def _phase_in(phase: Tensor, phases: tuple[int, ...]) -> Tensor:
    return torch.isin(phase, torch.tensor(phases, device=phase.device))


def category(forcing: Forcing, ego: Ego) -> Tensor:
    """Category codes ``[..., M]`` (index into :data:`CATEGORIES`) of onsets now."""
    junction = _phase_in(ego.phase, JUNCTION_PHASES)[..., None]
    code = torch.full_like(forcing.hard, CATEGORIES.index("other"), dtype=torch.long)
    code = torch.where(ego.recent[..., None], CATEGORIES.index("cut_in"), code)
    code = torch.where(forcing.yielding | junction, CATEGORIES.index("junction"), code)
    return torch.where(forcing.pedestrian, CATEGORIES.index("crosswalk"), code)


def giving_way(phase: Tensor) -> Tensor:
    """Whether the ego in `phase` (codes ``[...]``) gives way on its approach to the T's
    junction, where the give-way line and the crosswalk may make it stop: the braking of its
    followers is then not its doing (no invasive action, and not in eq. 8's sum)."""
    return _phase_in(phase, GIVING_WAY_PHASES)


def excluded(forcing: Forcing, ego: Ego) -> Tensor:
    """Road users ``[..., M]`` whose onsets now are no invasive action: followers of an ego
    giving way on its approach, or of an ego that does no manoeuvre."""
    giving = giving_way(ego.phase)
    on_turn = ego.phase == PHASES.index("arc")
    manoeuvring = ego.braking | ego.recent | on_turn
    return forcing.follower & (giving | ~manoeuvring)[..., None]


def count(
    forced: Tensor, counted_in: Tensor, forcing: Forcing, ego: Ego
) -> tuple[Tensor, Tensor, Tensor]:
    """One simulation step of the rule: from the previous `forced` flags and `counted_in` (the
    manoeuvre + 1 each road user ``[..., M]`` was last counted in, 0: never), the road users'
    `forcing` and the `ego`; returns the new flags, the new `counted_in` and this step's
    invasive actions per category ``[..., 4]``."""
    now = forcing.hard | (forced & forcing.holding)
    tag = (ego.manoeuvre + 1)[..., None]
    new = now & ~forced & ~excluded(forcing, ego) & (counted_in != tag)
    counted_in = torch.where(new, tag, counted_in)
    codes = torch.nn.functional.one_hot(category(forcing, ego), len(CATEGORIES))
    return now, counted_in, (codes & new[..., None]).sum(-2)


def advance_manoeuvre(
    key: Tensor, previous_key: Tensor, manoeuvre: Tensor, start: Tensor, sim_time: Tensor
) -> tuple[Tensor, Tensor]:
    """The ego's manoeuvre counter and its start time ``[...]`` once its manoeuvre key went
    from `previous_key` to `key` at `sim_time`."""
    changed = key != previous_key
    return manoeuvre + changed.long(), torch.where(changed, sim_time, start)
