"""search.model=interactive: the others react to the ego, predicted from observables only."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from bida.envs.convert import scene_world
from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.core.reward import RewardConfig
from bida.envs.world.highway import IDLE, LANE_RIGHT, HighwayWorld
from bida.envs.world.intersection import FASTER, SLOWER, IntersectionWorld
from bida.envs.world.models import MODEL
from bida.search import make_model
from bida.search.config import Prediction
from tests.helpers import cut_in_scene, waiting_at_the_line, walking_on_the_side_crosswalk


def roll(model, root, actions: list[int]):
    state, steps = root.state[:, None], []
    for action in actions:
        steps.append(model.step(root.context, state, torch.tensor([[action]])))
        state = steps[-1].state
    return steps


def test_a_follower_brakes_when_the_ego_cuts_in_and_the_reward_sees_it():
    world = cut_in_scene()
    model = make_model(world, 0.125, Prediction.interactive)
    root = model.root(world)
    v = float(root.state["speed"][0])
    cut_in = roll(model, root, [LANE_RIGHT, IDLE, IDLE])
    stay = roll(model, root, [IDLE, IDLE, IDLE])
    assert float(cut_in[-1].state["o_speed"][0, 0, 0]) < v - 1.0  # it brakes behind the ego
    assert float(stay[-1].state["o_speed"][0, 0, 0]) == pytest.approx(v, abs=0.05)
    # eq. 8: the same cut-in with the interaction term weighted 0 scores higher
    quiet = cut_in_scene(reward=RewardConfig(interaction=0.0))
    quiet_model = make_model(quiet, 0.125, Prediction.interactive)
    unweighted = roll(quiet_model, quiet_model.root(quiet), [LANE_RIGHT, IDLE, IDLE])
    assert float(cut_in[1].reward) < float(unweighted[1].reward) - 1e-4
    assert float(stay[1].reward) == pytest.approx(
        float(roll(quiet_model, quiet_model.root(quiet), [IDLE, IDLE])[1].reward)
    )


def junction(**config) -> IntersectionWorld:
    world = IntersectionWorld(IntersectionConfig(**config), batch=1, seed=0)
    world.reset()
    return world


def place(world: IntersectionWorld, column: int, lane: tuple, s: float, speed: float) -> None:
    lanes, state = world.lanes, world.state
    index = torch.tensor([lanes.index[lane]])
    x, y, heading = lanes.pose(index, torch.tensor([s], dtype=world.dtype))
    for key, value in (("x", x), ("y", y), ("heading", heading)):
        state[key][0, column] = value[0]
    state["speed"][0, column] = speed
    state["lane"][0, column] = state["target_lane"][0, column] = index[0]
    state["present"][0, column] = True


def test_a_priority_vehicle_is_predicted_along_its_turn_where_the_world_drives_it():
    """An eastbound vehicle turning right into the side road at 9 m/s runs wide of the arc under
    the world's lane keeping; the model, steering it by the same controller, predicts it within
    half a metre of the world for two seconds, while its lane's centre (the model before) is
    over half a metre off and constant velocity leaves the arc."""
    # no pedestrians: the turn's geometry, not a stop for the side road's crosswalk
    world = junction(vehicles_count=1, pedestrians_per_crosswalk=0)
    arc = ("Wj", "Sj", 0)  # main-road priority
    place(world, 1, arc, s=1.0, speed=9.0)
    lanes, lane, s = world.lanes, torch.tensor(world.lanes.index[arc]), world.state
    route = next(r for r in world.routes.tolist() if int(lane) in r)
    s["route"][0, 1], s["route_pos"][0, 1] = torch.tensor(route), route.index(int(lane))
    s["target_speed"][0, 1], s["accel"][0, 1] = 9.0, 0.0
    world.positions_changed()
    assert float(lanes.priority[lane]) == 3.0
    cx = s["x"][0, 1] + 9.0 * math.cos(float(s["heading"][0, 1]))
    cy = s["y"][0, 1] + 9.0 * math.sin(float(s["heading"][0, 1]))
    model = make_model(world, 0.125, Prediction.interactive)
    steps = roll(model, model.root(world), [IDLE] * 4)  # two seconds
    off_centre = []
    for k, step in enumerate(steps):
        world.step(torch.tensor([IDLE]))
        x, y = step.state["o_x"][0, 0, 0], step.state["o_y"][0, 0, 0]
        assert float(torch.hypot(x - s["x"][0, 1], y - s["y"][0, 1])) < 0.5
        if k < 2:  # the first second, on the arc
            off = lanes.local_coordinates(lane, s["x"][0, 1], s["y"][0, 1])[1]
            off_centre.append(abs(float(off)))
    assert max(off_centre) > 0.5
    # under constant velocity it leaves the arc: the turn bends within the second
    assert abs(float(lanes.local_coordinates(lane, cx, cy)[1])) > 1.0


def test_a_vehicle_before_the_fork_is_also_predicted_on_its_turn():
    """A westbound vehicle on the lane its straight route and its left turn into the side road
    share (which it takes is not observed; the world draws it): the ego standing in the side
    road's mouth is in the turn's path, and the interactive model predicts the contact through
    the vehicle's ghost on the turn; without the ghost (straight on only) it predicts none."""
    world = junction(vehicles_count=1, pedestrians_per_crosswalk=0)
    s = world.state
    s["y"][0, 0], s["speed"][0, 0] = 6.0, 0.0
    place(world, 1, ("E", "Ej", 0), s=185.0, speed=10.0)  # 15 m before the fork
    world.positions_changed()
    model = make_model(world, 0.125, Prediction.interactive)
    root = model.root(world)
    assert bool(root.context["r_ghost"][0, 0])
    with_ghost = [bool(step.terminal) for step in roll(model, root, [SLOWER] * 6)]
    ghosts = root.context["r_ghost"].shape[-1]
    root.context["contact_present"][:, -ghosts:] = False  # the ghosts come last
    straight_only = [bool(step.terminal) for step in roll(model, root, [SLOWER] * 6)]
    assert any(with_ghost) and not any(straight_only)
    # past the fork, on the straight lane, there is no other route: no ghost
    place(world, 1, ("Ej", "Wj", 0), s=2.0, speed=10.0)
    world.positions_changed()
    past = make_model(world, 0.125, Prediction.interactive).root(world)
    assert not bool(past.context["r_ghost"][0, 0])


def test_a_pedestrian_on_the_crosswalk_is_predicted_to_cross_and_a_standing_one_to_stand():
    world = junction(vehicles_count=0)
    s = world.state
    s["walk_along"][0] = torch.tensor([4.0, 0.0], dtype=world.dtype)
    s["walk_v"][0] = torch.tensor([1.2, 0.0], dtype=world.dtype)
    s["walk_forward"][0] = torch.tensor([True, True])
    world._place_walkers(s)
    model = make_model(world, 0.125, Prediction.interactive)
    out = roll(model, model.root(world), [IDLE, IDLE])[-1]  # one second
    walked = out.state["o_walk_along"][0, 0]
    assert float(walked[0]) == pytest.approx(4.0 + 1.2, abs=1e-5)
    assert float(walked[1]) == 0.0


@pytest.mark.parametrize("ego_speed, waits", [(10.0, True), (0.0, False)])
def test_a_pedestrian_is_predicted_to_wait_on_the_kerb_for_an_ego_that_could_not_stop(
    ego_speed, waits
):
    world = junction(vehicles_count=0)
    s, cw = world.state, 0  # the side road's crosswalk, which the ego drives over
    assert world.crosswalks[cw].name == "side"
    kerb = float(world.cw_from[cw]) - 0.05  # the next step leaves the kerb
    s["walk_crosswalk"][0] = torch.tensor([cw, 1])
    s["walk_along"][0] = torch.tensor([kerb, 0.0], dtype=world.dtype)
    s["walk_v"][0] = torch.tensor([1.2, 0.0], dtype=world.dtype)
    s["walk_forward"][0] = torch.tensor([True, True])
    world._place_walkers(s)
    # the ego on its lane 9 m before the crosswalk (10.4 m from the pedestrian's first step
    # onto the carriageway, on the far side): 10 m/s stops in 10 m at 5 m/s^2
    step_y = world.cw_start[cw, 1] + (kerb + 0.1) * world.cw_dir[cw, 1]
    s["y"][0, 0] = step_y - 9.0 * math.sin(float(s["heading"][0, 0]))
    s["speed"][0, 0] = ego_speed
    world.positions_changed()
    model = make_model(world, 0.125, Prediction.interactive)
    out = roll(model, model.root(world), [IDLE])[-1]  # half a second
    walked = float(out.state["o_walk_along"][0, 0, 0])
    assert (walked < float(world.cw_from[cw])) == waits


def hidden_draws_changed(world, generator: torch.Generator) -> None:
    """Redraw what the ego cannot observe: desired speeds, IDM exponents, MOBIL timers, routes,
    the pedestrians' walking speeds and kerb waits."""
    s = world.state
    for key in ("target_speed", "delta", "timer", "walk_speed", "walk_wait", "walk_waits"):
        if key in s.keys():
            value = s[key]
            noise = torch.rand(value.shape, generator=generator, dtype=value.dtype)
            if key == "target_speed":
                value[:, 1:] = 5.0 + 20.0 * noise[:, 1:]
            else:
                s[key] = value * (0.5 + noise)
    if "route" in s.keys():
        s["route"][:, 1:] = s["route"][:, 1:].flip(0)
        s["route_pos"][:, 1:] = torch.randint(
            0, 3, s["route_pos"][:, 1:].shape, generator=generator
        )
    if "lane_changes" in s.keys():
        s["lane_changes"] = ~s["lane_changes"]


@pytest.mark.parametrize(
    "world",
    [
        lambda: HighwayWorld(HighwayConfig(vehicles_count=20), batch=8, seed=5),
        lambda: IntersectionWorld(IntersectionConfig(vehicles_count=8), batch=8, seed=5),
    ],
    ids=["highway", "intersection"],
)
def test_no_hidden_draw_is_read(world):
    def predict(w):
        model = make_model(w, 0.125, Prediction.interactive)
        root = model.root(w)
        b = root.state.batch_size[0]
        state = root.state[:, None].expand(b, model.n_actions).clone()
        actions = torch.arange(model.n_actions).expand(b, -1)
        out = []
        for _ in range(3):
            step = model.step(root.context, state, actions)
            out += [step.observation, step.reward, step.state["o_speed"]]
            state = step.state
        return out

    reference, changed, control = world(), world(), world()
    for w in (reference, changed, control):
        w.reset()
    hidden_draws_changed(changed, torch.Generator().manual_seed(0))
    for a, b in zip(predict(reference), predict(changed), strict=True):
        assert torch.equal(a, b)
    # an observable change does change the prediction (the comparison can fail)
    control.state["speed"][:, 1:] *= 0.7
    assert any(
        not torch.equal(a, b) for a, b in zip(predict(reference), predict(control), strict=True)
    )


def test_the_model_sees_the_worlds_crash_of_a_near_miss_behind_a_passing_car():
    """The ego creeps out of the side road's mouth onto its arc just as an eastbound car passes
    in front of it: the boxes never overlap at a substep of the model, but the world, which tests
    every 1 / simulation_frequency whether the boxes moved by their velocities touch (highway-
    env's ``will_intersect``), crashes both. The model's swept contact test predicts the crash in
    the same decision; sampling the boxes at its substeps (the test before it) predicted none."""
    world = junction(vehicles_count=1, pedestrians_per_crosswalk=0)
    lanes, s = world.lanes, world.state
    place(world, 0, ("Sj", "Wj", 0), s=1.546, speed=2.93)
    place(world, 1, ("Wj", "Ej", 0), s=2.541, speed=14.42)
    s["target_speed"][0] = torch.tensor([4.167, 15.908], dtype=s["target_speed"].dtype)
    eastbound = lanes.index[("Wj", "Ej", 0)]
    route = next(r for r in world.routes.tolist() if eastbound in r)
    s["route"][0, 1] = torch.tensor(route)
    s["route_pos"][0, 1] = route.index(eastbound)
    world.positions_changed()
    model = make_model(world, 0.125, Prediction.interactive)
    root = model.root(world)
    actions = [FASTER, IDLE]
    steps = roll(model, root, actions)
    crashed = []
    for action in actions:
        world.step(torch.tensor([action]))
        crashed.append(bool(world.state["crashed"][0, 0]))
    assert crashed == [False, True]
    assert [bool(step.terminal) for step in steps] == [False, True]
    assert float(steps[1].reward) < float(steps[0].reward) - 1.0  # eq. 4's collision penalty


def eastbound_towards_the_west_crosswalk(speed: float, accel: float = 0.0) -> IntersectionWorld:
    """A vehicle on the west arm driving east (route W -> Wj -> Ej -> E) 30 m before the west
    crosswalk's stop line, one pedestrian in the middle of that crosswalk and one standing on
    the side road's kerb."""
    world = junction(vehicles_count=1)
    s, west = world.state, 1
    assert world.crosswalks[west].name == "west"
    route = world.routes[0]
    assert route.tolist() == [world.lanes.index[lane] for lane in (("W", "Wj", 0),)] + [1, 4]
    place(world, 1, ("W", "Wj", 0), s=float(world.stops[route[0], west]) - 30.0, speed=speed)
    s["route"][0, 1], s["route_pos"][0, 1] = route, 0
    s["target_speed"][0, 1], s["accel"][0, 1] = speed, accel
    s["walk_crosswalk"][0] = torch.tensor([0, west])
    s["walk_along"][0] = torch.tensor([0.0, 5.0], dtype=world.dtype)
    s["walk_speed"][0] = s["walk_v"][0] = torch.tensor([0.0, 1.0], dtype=world.dtype)
    s["walk_wait"][0] = torch.tensor([20.0, 0.0], dtype=world.dtype)
    s["walk_forward"][0] = torch.tensor([True, True])
    world._place_walkers(s)
    world.positions_changed()
    return world


def test_a_vehicle_is_predicted_to_stop_for_a_busy_crosswalk_where_the_world_stops():
    stop_line = None
    for busy in (True, False):
        world = eastbound_towards_the_west_crosswalk(speed=10.0)
        if not busy:  # the pedestrian stands on the far kerb instead
            world.state["walk_along"][0, 1] = float(world.cw_length[1])
            world.state["walk_v"][0, 1] = 0.0
            world._place_walkers(world.state)
        lanes, lane = world.lanes, torch.tensor(0)
        stop_line = float(world.stops[0, 1])
        model = make_model(world, 0.125, Prediction.interactive)
        steps = roll(model, model.root(world), [SLOWER] * 6)  # three seconds
        for _ in range(6):
            world.step(torch.tensor([SLOWER]))
        s = world.state
        predicted, _ = lanes.local_coordinates(lane, steps[-1].state["o_x"][0, 0, 0], 1.8)
        simulated, _ = lanes.local_coordinates(lane, s["x"][0, 1], s["y"][0, 1])
        front = float(predicted) + MODEL.length / 2
        assert (front < stop_line) == busy
        assert (float(simulated) + MODEL.length / 2 < stop_line) == busy
        if busy:  # where the world stops it, within a metre
            assert float(predicted) == pytest.approx(float(simulated), abs=1.0)


@pytest.mark.parametrize("accel, speeds_up", [(0.0, False), (1.0, True)])
def test_a_vehicle_below_the_limit_is_predicted_to_cruise_unless_it_accelerates(accel, speeds_up):
    """A vehicle at 9 m/s (the limit is 16.7) that does not accelerate cruises at its desired
    speed: predicted to keep it (taken at the limit, a leader pulled away in the prediction from
    an ego that then ran into it); one still accelerating is predicted to go on to the limit."""
    world = eastbound_towards_the_west_crosswalk(speed=9.0, accel=accel)
    world.state["walk_along"][0, 1] = 0.0  # the crosswalk free
    world.state["walk_v"][0, 1] = 0.0
    world._place_walkers(world.state)
    model = make_model(world, 0.125, Prediction.interactive)
    steps = roll(model, model.root(world), [SLOWER] * 4)  # two seconds
    speed = float(steps[-1].state["o_speed"][0, 0, 0])
    assert (speed > 9.0 + 1.0) == speeds_up
    assert speed > 9.0 - 0.05


def test_a_wreck_is_predicted_to_slide_on_along_its_heading_as_the_worlds_does():
    """A vehicle crashed (by another, say) slides on unsteered, braking, as highway-env's
    crashed vehicles do: the model puts it where the world does, not back on its lane (the
    wrecks of two SVs slid into the ego standing in the side road's mouth)."""
    world = junction(vehicles_count=1, pedestrians_per_crosswalk=0)
    place(world, 1, ("Sj", "S", 0), s=2.0, speed=9.0)
    s = world.state
    s["heading"][0, 1] += 0.5  # turned towards the ego's lane by the crash
    s["crashed"][0, 1] = True
    world.positions_changed()
    model = make_model(world, 0.125, Prediction.interactive)
    steps = roll(model, model.root(world), [SLOWER] * 2)  # one second
    for _ in range(2):
        world.step(torch.tensor([SLOWER]))
    x, y = steps[-1].state["o_x"][0, 0, 0], steps[-1].state["o_y"][0, 0, 0]
    assert float(torch.hypot(x - s["x"][0, 1], y - s["y"][0, 1])) < 0.2
    lane = torch.tensor(world.lanes.index[("Sj", "S", 0)])
    assert abs(float(world.lanes.local_coordinates(lane, s["x"][0, 1], s["y"][0, 1])[1])) > 1.0


@pytest.mark.parametrize("prediction", list(Prediction))
def test_a_lane_change_is_legal_only_where_mobils_safety_criterion_admits_it(prediction):
    """highway-env's IDM of the new follower behind the ego decides, on both sides of b_safe."""
    road = Road(RoadNetwork.straight_road_network(5))
    verdicts = {}
    for behind in (20.0, 50.0, 56.0, 62.0, 70.0, 120.0):
        world = cut_in_scene()
        s = world.state
        s["x"][0, 1] = -behind
        s["speed"][0, 1] = s["target_speed"][0, 1] = 22.0
        world.positions_changed()
        ego_v, w = float(s["speed"][0, 0]), world.p.lane_width
        ego = Vehicle(road, [0.0, w], 0.0, ego_v)
        follower = IDMVehicle(road, [-behind, 2 * w], 0.0, 22.0, target_speed=22.0)
        safe = follower.acceleration(follower, ego) >= -MODEL.lane_change_max_braking
        for braking in (None, MODEL.lane_change_max_braking):
            model = make_model(world, 0.125, prediction, lane_change_braking=braking)
            root = model.root(world)
            legal = model.legal(root.context, root.state[:, None])[0, 0]
            assert bool(legal[LANE_RIGHT]) == (braking is None or safe)
        verdicts[behind] = safe
    assert not verdicts[20.0] and verdicts[120.0] and len(set(verdicts.values())) == 2


def test_the_search_model_charges_no_follower_of_an_ego_giving_way():
    """The interactive model predicts the follower braking behind the waiting ego, and its
    reward is the same with eq. 8 weighted 0."""
    env = waiting_at_the_line()
    world = scene_world(env, torch.float64)
    rewards = []
    for weight in (None, 0.0):
        if weight is not None:
            world.p = replace(world.p, reward=replace(world.p.reward, interaction=weight))
        model = make_model(world, 0.125, Prediction.interactive)
        root = model.root(world)
        state, total = root.state[:, None], 0.0
        for _ in range(3):
            step = model.step(root.context, state, torch.tensor([[SLOWER]]))
            state, total = step.state, total + float(step.reward)
        rewards.append(total)
    assert float(state["o_speed"][0, 0, 0]) < 9.0 - 3.0  # it brakes behind the ego
    assert rewards[0] == pytest.approx(rewards[1], abs=1e-9)


@pytest.mark.parametrize("prediction", list(Prediction))
@pytest.mark.parametrize("stops", [True, False])
def test_with_crosswalk_stops_the_model_stops_the_ego_where_the_world_does(prediction, stops):
    env = walking_on_the_side_crosswalk(stops)
    world = scene_world(env, torch.float64)
    line = float(world.stops[world.ego_route[0], 0])
    model = make_model(world, 0.125, prediction)
    steps = roll(model, model.root(world), [FASTER] * 8)  # 4 s
    for _ in range(8):
        world.step(torch.tensor([FASTER]))
    lane = world.ego_route[0]
    predicted, _ = world.lanes.local_coordinates(
        lane, steps[-1].state["x"][0, 0], steps[-1].state["y"][0, 0]
    )
    simulated, _ = world.lanes.local_coordinates(
        lane, world.state["x"][0, 0], world.state["y"][0, 0]
    )
    assert (float(predicted) + MODEL.length / 2 < line) == stops
    assert (float(simulated) + MODEL.length / 2 < line) == stops
    if stops:  # where the world stops the ego, within a metre
        assert float(predicted) == pytest.approx(float(simulated), abs=1.0)
