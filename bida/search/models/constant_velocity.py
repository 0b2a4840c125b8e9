"""The lean T(s, a) of eq. 13 both scenarios share: every road user but the ego keeps its
velocity, the ego follows the meta-action with the worlds' controllers for one decision.

The others in closed form: a road user at (x, y) with speed v and heading h at the root is at
(x + v cos(h) t, y + v sin(h) t) at time t below it (the worlds' bicycle model with zero
controls), so a node stores only the ego and t, and the others live once per root in the
context. The ego integrates the worlds' equations (speed P-controller, scenario steering, the
ego's acceleration limits, kinematic bicycle; highway-env's action clipping never binds for an
ego below MAX_SPEED that has not crashed, so it is left out) at a coarse
``dt`` (a few substeps per decision, not the world's 1 / simulation_frequency). At every substep
the ego's box is tested against the others' over the time since the substep before (the worlds'
rectangle test, swept as their ``will_intersect``: see ``_contacts``), off-road and the task;
the clearance feeds the reward; a collision or completion stops the decision's averages, as in
the world. The reward is the worlds' (eq. 3-8 on per-decision averages) with interaction 0: no
one reacts to the ego under constant velocity (the models of :mod:`.interactive` override the
``_others_*`` hooks to let them react). Terminal: collision, off-road, task complete.

Substep size: the contact test is swept over each substep, so no contact falls between
substeps; the ego's controls and the others' reactions are integrated at ``dt``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.core.metrics import box_clearance
from bida.envs.core.observation import scenario_observation
from bida.envs.core.reward import reward_terms, total_reward
from bida.envs.world.base import EgoTask, World
from bida.envs.world.models import MODEL, bicycle_step, next_target_speed, rectangles_overlap
from bida.envs.world.prediction import constant_velocity_positions, velocity
from bida.errors import require
from bida.search.models.protocol import Root, Step

ACTION_TARGETS = ("target_speed", "speed_index", "target_lane")
"""The ego's fields a meta-action sets."""

Fields = dict[str, Tensor]
"""A context or state as a plain dict of its tensors (cheaper to read than a TensorDict)."""


class ConstantVelocityModel:
    """Base of the scenario models, built on the world whose scenes the search plans in (its
    scenario config, target speeds, device and dtype). Subclasses give the meta-actions, the
    ego's steering, off-road and task tests, the task features, and the root's others."""

    n_actions: int
    faster: int
    slower: int
    idle: int

    def __init__(self, world: World, dt: float) -> None:
        p = world.p
        interval = 1.0 / p.policy_frequency
        substeps = round(interval / dt)
        require(
            substeps >= 1 and abs(substeps * dt - interval) < 1e-9,
            "model_dt",
            f"must divide the decision interval 1 / policy_frequency ({interval} s), got {dt}",
        )
        self.p, self.dt, self.substeps = p, dt, substeps
        self.times = dt * torch.arange(1, substeps + 1, dtype=world.dtype, device=world.device)
        self.device, self.dtype = world.device, world.dtype
        self.target_speeds = world.target_speeds
        self.size = torch.tensor([MODEL.length, MODEL.width], dtype=self.dtype, device=self.device)

    # --- roots -------------------------------------------------------------------------------
    def root(self, source: World | TensorDict, index: Tensor | int | None = None) -> Root:
        """Roots from the scenes of a world (or a world's state ``[B]``): all, or those
        `index` selects."""
        state = self._root_state(source, index)
        b = state.batch_size[0]
        others = self._others(state)
        others["vx"], others["vy"] = velocity(others["heading"], others["speed"])
        context = TensorDict({**others, **self._context(state)}, batch_size=[b]).clone()
        ego = {
            "x": state["x"][:, 0],
            "y": state["y"][:, 0],
            "heading": state["heading"][:, 0],
            "speed": state["speed"][:, 0],
            "target_speed": state["target_speed"][:, 0],
            "speed_index": state["speed_index"],
            "last_controls": state["last_controls"],
            "time": torch.zeros(b, dtype=self.dtype, device=self.device),
            **self._ego(state),
        }
        return Root(context, TensorDict(ego, batch_size=[b]).clone())

    @staticmethod
    def _root_state(source: World | TensorDict, index: Tensor | int | None) -> TensorDict:
        state = source.state if isinstance(source, World) else source
        if index is None:
            return state
        return state[torch.as_tensor(index, device=state.device).reshape(-1)]

    def _vehicle_columns(self, state: TensorDict) -> Fields:
        """The others' fields of the world's vehicle columns 1.. (boxes of the vehicle size)."""
        fields = {key: state[key][:, 1:] for key in ("x", "y", "heading", "speed", "present")}
        zero = torch.zeros_like(fields["x"])
        fields.update(length=zero + MODEL.length, width=zero + MODEL.width, pedestrian=zero)
        return fields

    def _others(self, state: TensorDict) -> Fields:
        """The road users other than the ego ``[B, M]`` at the root (the T adds pedestrians)."""
        return self._vehicle_columns(state)

    def _context(self, state: TensorDict) -> Fields:
        """Scenario fields ``[B]`` of the root (the task)."""
        return {}

    def _ego(self, state: TensorDict) -> Fields:
        """Scenario fields ``[B]`` of the ego (its target lane)."""
        return {}

    # --- one decision ------------------------------------------------------------------------
    def observe(self, context: TensorDict, state: TensorDict) -> Tensor:
        """The worlds' observation ``[B, W, K + 1, F]`` of states ``[B, W]``."""
        return self._observe(dict(context.items()), dict(state.items()))

    def _observe(self, context: Fields, ego: Fields, task: EgoTask | None = None) -> Tensor:
        """The observation of ego states ``[B, W]`` (`task`: their task, when already known)."""
        x, y, heading, speed = self._others_now(context, ego)
        pedestrian = context["pedestrian"][:, None].expand_as(x)
        others = torch.stack([x, y, heading, speed, pedestrian], -1)
        present = context["present"][:, None].expand_as(x)
        task = self._task(context, ego) if task is None else task
        own = torch.stack([ego["x"], ego["y"], ego["heading"], ego["speed"]], -1)
        return scenario_observation(
            self.p, own, others, present, task.features, task.heading
        ).float()

    def legal(self, context: TensorDict, state: TensorDict) -> Tensor:
        """Actions ``[B, W, A]`` whose meta-action sets the ego's targets otherwise than IDLE
        does (a lane change off the road, FASTER at the top target speed: IDLE again), and
        IDLE: every action applied at once, along a last dimension."""
        after = {key: value[..., None] for key, value in state.items() if value.dim() == 2}
        actions = torch.arange(self.n_actions, device=self.device)
        self._speed_action(after, actions)
        self._meta_action(after, actions)
        targets = torch.stack(
            [
                after[k].to(self.dtype).expand(*state.batch_size, self.n_actions)
                for k in ACTION_TARGETS
                if k in after
            ],
            -1,
        )
        return (targets != targets[..., self.idle, None, :]).any(-1) | (actions == self.idle)

    def step(self, context: TensorDict, state: TensorDict, action: Tensor) -> Step:
        p = self.p
        context, ego = dict(context.items()), dict(state.items())
        self._speed_action(ego, action)
        self._meta_action(ego, action)
        low, high = p.ego_accel_limits
        self._others_decide(context, ego)
        start = (ego["x"], ego["y"], *self._contacts_now(context, ego))  # at the node
        path, reactions = [], []
        for _ in range(self.substeps):
            steering, accel = self._controls(context, ego)
            accel = accel.clamp(low, high)
            ego["x"], ego["y"], ego["heading"], ego["speed"] = bicycle_step(
                ego["x"], ego["y"], ego["heading"], ego["speed"], steering, accel, self.dt
            )
            path.append(
                torch.stack([ego["x"], ego["y"], ego["heading"], ego["speed"], accel, steering])
            )
            reactions.append(self._others_react(context, ego))
            ego["time"] = ego["time"] + self.dt  # the substep's, for the controls of the next
        # the watch of every substep at once, on the path [B, W * S]
        b, w, substeps = *action.shape, self.substeps
        x, y, heading, speed, accel, steering = torch.stack(path, -1).flatten(2).unbind(0)
        times = (state["time"][..., None] + self.times).flatten(1)
        pose = {"x": x, "y": y, "heading": heading}
        others, interaction = self._others_on_path(context, times, reactions)
        hit, clearance = self._contacts(context, pose, others, start)
        task = self._task(context, pose)  # every substep at once; the last one is the new state's
        out, complete = task.offroad, task.complete
        crash = (hit | out).view(b, w, substeps)
        win = complete.view(b, w, substeps) & ~crash
        ended = (crash | win).cumsum(-1)
        running = (ended - (crash | win).long()) == 0  # no collision or completion before
        live = running.to(self.dtype)
        n = live.sum(-1)
        mean = lambda v: (v.view(b, w, substeps) * live).sum(-1) / n  # noqa: E731
        crashed, success = (crash & running).any(-1), (win & running).any(-1)
        far = torch.full_like(clearance, float("inf")).view(b, w, substeps)
        min_distance = torch.where(running, clearance.view(b, w, substeps), far).amin(-1)
        controls = torch.stack([mean(accel), mean(steering)], -1)
        delta = controls - ego["last_controls"]
        ego["last_controls"] = controls
        ego["time"] = times.view(b, w, substeps)[..., -1]
        terms = reward_terms(
            p.reward,
            collided=crashed,
            completed=success,
            no_feasible_plan=torch.zeros_like(crashed),
            min_distance=min_distance.clamp(max=p.sensing_range),
            offroad=(out.view(b, w, substeps) & running).any(-1),
            speed=mean(speed),
            target_speed=p.speed_limit,
            delta_accel=delta[..., 0],
            delta_steering=delta[..., 1],
            interaction_accel=mean(interaction),
        )
        new = TensorDict(ego, batch_size=state.batch_size)
        reward = total_reward(p.reward, terms)
        last = EgoTask(
            task.features.view(b, w, substeps, -1)[:, :, -1],
            task.heading.view(b, w, substeps)[..., -1],
            out.view(b, w, substeps)[..., -1],
            complete.view(b, w, substeps)[..., -1],
        )
        return Step(new, reward, crashed | success, self._observe(context, ego, last))

    @staticmethod
    def _contact_boxes(context: Fields) -> tuple[Tensor, Tensor, Tensor]:
        """(present, length, width) ``[B, M]`` of the road users the ego must not touch."""
        return context["present"], context["length"], context["width"]

    def _contacts(
        self,
        context: Fields,
        pose: Fields,
        others: tuple[Tensor, Tensor, Tensor],
        start: tuple[Tensor, Tensor, Tensor, Tensor],
    ) -> tuple[Tensor, Tensor]:
        """Whether the ego's box at the substeps' poses ``[B, W * S]`` touches another road
        user's at its poses (x, y, heading) ``[B, W * S, M]`` at any time since the substep
        before (the first since the node's: ego x, y ``[B, W]`` and the others' ``[B, W, M]``
        in `start`) or within the worlds' next step, and its clearance to the nearest (the
        worlds' rectangle and gap tests).

        Swept, not sampled: the worlds test every 1 / simulation_frequency whether two boxes,
        each moved by its velocity over that step, touch (highway-env's ``will_intersect``) and
        crash both if so, so a contact shorter than a substep, or a near miss behind a passing
        car, ends the episode there and must end the model's walk too."""
        x, y, heading = others
        present, length, width = self._contact_boxes(context)
        present = present[:, None]
        back = self._a_substep_back
        ego_x, ego_y = back(pose["x"], start[0]), back(pose["y"], start[1])
        other_x, other_y = back(x, start[2]), back(y, start[3])
        ahead = 1.0 / (self.p.simulation_frequency * self.dt)  # the worlds' step, in substeps
        onward = lambda now, earlier: now + ahead * (now - earlier)  # noqa: E731
        hit = rectangles_overlap(
            onward(pose["x"], ego_x)[..., None],
            onward(pose["y"], ego_y)[..., None],
            pose["heading"][..., None],
            onward(x, other_x),
            onward(y, other_y),
            heading,
            MODEL.length,
            MODEL.width,
            (length[:, None], width[:, None]),
            (other_x - ego_x[..., None], other_y - ego_y[..., None]),
        )
        box = torch.stack([pose["x"], pose["y"], pose["heading"]], -1)
        others = torch.stack([x, y, heading], -1)
        sizes = torch.stack([length, width], -1)[:, None]
        gaps = box_clearance(box, self.size, others, sizes)
        gaps = torch.where(present, gaps, torch.full_like(gaps, float("inf")))
        return (hit & present).any(-1), gaps.amin(-1)

    def _a_substep_back(self, now: Tensor, first: Tensor) -> Tensor:
        """Values ``[B, W * S, ...]`` at the substeps one substep earlier: the node's `first`
        ``[B, W, ...]``, then the substeps' own but the last."""
        b, w = first.shape[:2]
        earlier = now.view(b, w, self.substeps, *now.shape[2:])[:, :, :-1]
        return torch.cat([first[:, :, None], earlier], 2).flatten(1, 2)

    # --- the others: constant velocity (eq. 13); a reactive model overrides these ----------
    def _others_now(self, context: Fields, ego: Fields) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """The others' (x, y, heading, speed) ``[B, W, M]`` beside ego states ``[B, W]``."""
        x, y = self._others_at(context, ego["time"])
        return x, y, *(context[key][:, None].expand_as(x) for key in ("heading", "speed"))

    def _contacts_now(self, context: Fields, ego: Fields) -> tuple[Tensor, Tensor]:
        """(x, y) ``[B, W, M]`` of what the ego must not touch, beside ego states ``[B, W]``."""
        return self._others_now(context, ego)[:2]

    def _others_decide(self, context: Fields, ego: Fields) -> None:
        """What the others decide at the start of a decision (nothing: they keep going)."""

    def _others_react(self, context: Fields, ego: Fields) -> Tensor | None:
        """One substep of the others beside the ego's new pose (nothing to integrate)."""
        return None

    def _others_on_path(
        self, context: Fields, times: Tensor, reactions: list
    ) -> tuple[tuple[Tensor, Tensor, Tensor], Tensor]:
        """The others' poses ``[B, X, M]`` along the ego's substeps at `times` ``[B, X]``, and
        the braking the ego causes ``[B, X]`` (none: nobody reacts)."""
        x, y = self._others_at(context, times)
        return (x, y, context["heading"][:, None].expand_as(x)), torch.zeros_like(times)

    def _others_at(self, context: Fields, time: Tensor) -> tuple[Tensor, Tensor]:
        """The others' positions ``[B, X, M]`` at times ``[B, X]`` below the root."""
        fields = (context[key][:, None] for key in ("x", "y", "vx", "vy"))
        return constant_velocity_positions(*fields, time[..., None])

    def _speed_action(self, ego: Fields, action: Tensor) -> None:
        """FASTER / SLOWER: the next target speed up / down from the current speed (the
        worlds' rule, highway-env's ``MDPVehicle``)."""
        ego["speed_index"], ego["target_speed"] = next_target_speed(
            self.target_speeds,
            ego["speed"],
            ego["speed_index"],
            ego["target_speed"],
            action == self.faster,
            action == self.slower,
        )

    def _meta_action(self, ego: Fields, action: Tensor) -> None:
        """The scenario's other meta-actions (lane changes)."""

    def _controls(self, context: Fields, ego: Fields) -> tuple[Tensor, Tensor]:
        """Steering and acceleration of the ego (the worlds' controllers)."""
        accel = MODEL.kp_a * (ego["target_speed"] - ego["speed"])
        return self._steering(context, ego), accel

    def _steering(self, context: Fields, ego: Fields) -> Tensor:
        raise NotImplementedError

    def _task(self, context: Fields, pose: Fields) -> EgoTask:
        """The ego's task at poses (x, y, heading) ``[B, X]``: the observation's task features
        and relative heading, off-road, task complete (the worlds' definitions)."""
        raise NotImplementedError
