"""Our deliberate deviations from highway-env (``bida.envs.core.vehicle.Deviations``), each in
highway-env and in the batched world alike, on a scene where highway-env's own rule shows the
artifact."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from highway_env.road.regulation import RegulatedRoad
from highway_env.vehicle.controller import ControlledVehicle

from bida.envs.convert import scene_world
from bida.envs.core.vehicle import MODEL
from bida.envs.scenarios.roads import JunctionRoad
from bida.envs.scenarios.traffic import YieldingVehicle
from tests.helpers import bare_intersection as t_scene
from tests.helpers import place_ego, put_on_lane, twin

SLOWER = 0


def test_a_standing_ego_keeps_a_moderate_steering_angle_in_both_backends():
    env, arc = t_scene(), ("Sj", "Wj", 0)
    place_ego(env, arc, 5.0)
    ego = env.vehicle
    ego.position = np.array(env.road.network.get_lane(arc).position(5.0, 0.05))  # 5 cm off
    ego.speed = 0.0
    highway_env = ControlledVehicle.steering_control(ego, arc)
    ours = ego.steering_control(arc)
    world = scene_world(env, torch.float64)
    assert abs(highway_env) == pytest.approx(MODEL.max_steering)  # its controller saturates
    assert abs(ours) < MODEL.max_steering / 2
    assert float(world._steering(world.state["target_lane"])[0, 0]) == pytest.approx(ours, abs=1e-9)


def test_a_vehicle_queued_at_a_standstill_never_drives_backwards_in_both_backends():
    env = t_scene()
    route = list(env.junction.routes["eastbound"])
    end = env.road.network.get_lane(route[0]).length
    put_on_lane(env, route[0], end - 30.0, 0.0, cls=YieldingVehicle, route=route)
    follower = put_on_lane(env, route[0], end - 37.0, 0.0, cls=YieldingVehicle, route=route)
    world = scene_world(env, torch.float64)
    start = follower.position.copy()
    for _ in range(4):
        env.step(SLOWER)
        world.step(torch.tensor([SLOWER]))
        assert follower.action["acceleration"] < 0  # IDM brakes on at a standstill
        assert follower.speed >= 0.0
        assert bool((world.state["speed"] >= 0).all())
    assert np.array_equal(follower.position, start)
    assert float(world.state["x"][0, 2]) == pytest.approx(start[0], abs=1e-9)


def test_a_departing_vehicle_leaves_before_the_end_of_its_lane_in_both_backends():
    env = t_scene()
    route = list(env.junction.routes["east_right_into_side"])
    last = env.road.network.get_lane(route[-1])
    # 15 m/s: past the lane's end within one decision (7.5 m), where the road's only successor
    # is the U-turn onto the ego's lane
    vehicle = put_on_lane(
        env, route[-1], last.length - 6.0, 15.0, cls=YieldingVehicle, route=route[-1:]
    )
    world = scene_world(env, torch.float64)
    env.step(SLOWER)
    assert vehicle not in env.road.vehicles
    assert last.local_coordinates(vehicle.position)[0] < last.length  # left before the end
    assert vehicle.lane_index == route[-1]
    for _ in range(2):  # within the removal window after two simulation steps, as highway-env
        world._simulation_step(1.0 / world.p.simulation_frequency)
    assert not bool(world.state["present"][0, 1])


def _kerb_scene(vehicle_back: float):
    """A pedestrian on the west crosswalk's kerb by the eastbound lane, its next step onto the
    carriageway, and an eastbound vehicle (stopping for pedestrians, as all of the T's) at
    10 m/s `vehicle_back` metres before the crosswalk."""
    env = t_scene(pedestrians=1)
    walker = next(w for w in env.road.pedestrians if w.crosswalk.name == "west")
    cw = walker.crosswalk
    walker.along, walker.forward, walker.wait = cw.road_from - 0.05, True, 0.0
    walker.position = cw.point(walker.along)
    for other in env.road.pedestrians:
        if other is not walker:
            other.along, other.wait = 0.0, 100.0
            other.position = other.crosswalk.point(0.0)
    lane_index = env.junction.routes["eastbound"][0]
    lane = env.road.network.get_lane(lane_index)
    crossing = lane.local_coordinates(cw.center)[0]
    route = list(env.junction.routes["eastbound"])
    put_on_lane(env, lane_index, crossing - vehicle_back, 10.0, cls=YieldingVehicle, route=route)
    return env, walker, scene_world(env, torch.float64)


@pytest.mark.parametrize("vehicle_back, waits", [(9.0, True), (60.0, False)])
def test_a_pedestrian_does_not_step_out_in_front_of_a_vehicle_that_cannot_stop(vehicle_back, waits):
    # 10 m/s stops in 10 m at 5 m/s^2 (+ 3.1 m of reach): at 9 m the pedestrian waits on the
    # kerb while the vehicle passes; at 60 m it steps out (and the vehicle stops for it)
    env, walker, world = _kerb_scene(vehicle_back)
    env.step(SLOWER)
    world.step(torch.tensor([SLOWER]))
    column = [w.crosswalk.name for w in env.road.pedestrians].index("west")
    ours = float(world.state["walk_along"][0, column])
    assert (not walker.on_carriageway) == waits
    assert ours == pytest.approx(walker.along, abs=1e-9)


@pytest.mark.parametrize("forward, walks", [(True, False), (False, True)])
def test_a_pedestrian_beside_a_vehicle_steps_away_from_it_not_towards_it(forward, walks):
    # a pedestrian on the west crosswalk 2.3 m from a car standing across it on the westbound
    # lane (touching distance: 3.1 m): its step towards the car it does not take, its step
    # away it does (standing still there turned near misses at the T's exit into hits)
    env = t_scene(pedestrians=1)
    walker = next(w for w in env.road.pedestrians if w.crosswalk.name == "west")
    cw = walker.crosswalk
    for other in env.road.pedestrians:
        other.along, other.wait = (5.0, 0.0) if other is walker else (0.0, 100.0)
        other.position = other.crosswalk.point(other.along)
    walker.forward = forward  # forward: towards the crosswalk's end, across the westbound lane
    route = list(env.junction.routes["westbound"])
    lane = env.road.network.get_lane(route[-1])
    car = put_on_lane(
        env, route[-1], lane.local_coordinates(cw.center)[0], 0.0, cls=YieldingVehicle, route=route
    )
    assert 2.0 < float(np.linalg.norm(walker.position - car.position)) < 3.0
    world = scene_world(env, torch.float64)
    env.step(SLOWER)
    world.step(torch.tensor([SLOWER]))
    column = [w.crosswalk.name for w in env.road.pedestrians].index("west")
    assert (walker.along != 5.0) == walks
    assert float(world.state["walk_along"][0, column]) == pytest.approx(walker.along, abs=1e-9)


def test_a_vehicle_turning_into_the_side_road_stops_for_its_crosswalk_from_the_main_road():
    # a pedestrian walking on the side road's crosswalk, a vehicle 12 m before the junction at
    # 14 m/s turning right into the side road: it sees the crosswalk two lanes ahead and stops
    # before it (looking one lane ahead, it saw it only on the short turn and hit the
    # pedestrian), in both backends
    env = t_scene(pedestrians=1)
    walker = next(w for w in env.road.pedestrians if w.crosswalk.name == "side")
    cw = walker.crosswalk
    for other in env.road.pedestrians:
        other.along, other.wait = (cw.road_from + 1.0, 0.0) if other is walker else (0.0, 100.0)
        other.position = other.crosswalk.point(other.along)
    walker.speed = 0.5  # slow: still on the carriageway when the vehicle arrives
    route = env.junction.routes["east_right_into_side"]
    first = env.road.network.get_lane(route[0])
    car = put_on_lane(env, route[0], first.length - 12.0, 14.0, cls=YieldingVehicle, route=route)
    assert env.road.distance_to_occupied_crosswalk(car) is not None
    world = scene_world(env, torch.float64)
    for _ in range(8):
        env.step(SLOWER)
        world.step(torch.tensor([SLOWER]))
    assert not car.crashed and not walker.hit
    assert not bool(world.state["crashed"][0, 1]) and not bool(world.state["walk_hit"].any())
    assert float(world.state["speed"][0, 1]) == pytest.approx(car.speed, abs=1e-6)


def _sv_crashes(env) -> int:
    u = env.unwrapped
    return sum(v.crashed for v in u.road.vehicles if v is not u.vehicle)


def test_a_vehicle_standing_in_anothers_path_makes_it_yield_whatever_the_priorities(monkeypatch):
    # development scene (twin seed 5, 10 SVs, the ego holding back): under highway-env's rule a
    # vehicle turning left across the main road yields on the main road's lane and is hit; with
    # the vehicle in whose path it stands yielding instead, nobody crashes, in both backends
    def decisions(env, world=None):
        for _ in range(16):
            env.step(SLOWER)
            if world is not None:
                world.step(torch.tensor([SLOWER]))

    env, world = twin("intersection", 5, duration=20)
    decisions(env, world)
    assert _sv_crashes(env) == 0 and not bool(world.state["crashed"][0, 1:].any())
    speeds = [v.speed for v in env.unwrapped.road.vehicles]
    assert world.state["speed"][0, : len(speeds)].tolist() == pytest.approx(speeds, abs=1e-6)

    def highway_envs_rule(self, v1, v2):
        yielding = RegulatedRoad.respect_priorities(v1, v2)
        if yielding is not None:
            yielding.yield_to = v2 if yielding is v1 else v1
        return yielding

    monkeypatch.setattr(JunctionRoad, "respect_priorities", highway_envs_rule)
    env, _ = twin("intersection", 5, duration=20)
    decisions(env)
    assert _sv_crashes(env) >= 2
