"""A T-intersection scene between highway-env
(:class:`~bida.envs.scenarios.intersection.IntersectionScenario`) and a batched world
(:class:`~bida.envs.world.intersection.IntersectionWorld`)."""

from __future__ import annotations

import torch

from bida.envs.convert.episode import load_episode, write_episode
from bida.envs.core.spawn import WAITS
from bida.envs.scenarios.roads import TJunction
from bida.envs.scenarios.traffic import YieldingVehicle
from bida.envs.world.intersection import IntersectionWorld
from bida.envs.world.lanes import ROUTE


def _full_route(junction: TJunction, remaining: list, destination) -> list:
    """The whole route a vehicle started on, from what is left of it (highway-env pops the
    lanes it has finished)."""
    for route in [junction.ego_route, *junction.routes.values()]:
        tail = route[len(route) - len(remaining) :] if remaining else []
        if route[-1] == destination and tail == list(remaining):
            return list(route)
    raise ValueError(f"no route of the T ends {remaining} at {destination}")


def _crosswalk_index(world: IntersectionWorld, crosswalk) -> int:
    return [cw.name for cw in world.crosswalks].index(crosswalk.name)


def load_scene(world: IntersectionWorld, env, index: int = 0) -> None:
    """Copy a highway-env T-intersection scene (``env.unwrapped``) into scene `index`."""
    u = env.unwrapped
    vehicles = [u.vehicle] + [v for v in u.road.vehicles if v is not u.vehicle]
    walkers = u.road.pedestrians
    if len(vehicles) > world.n or len(walkers) != world.walkers:
        raise ValueError(
            f"the scene has {len(vehicles)} vehicles and {len(walkers)} pedestrians, the world "
            f"room for {world.n} and {world.walkers}"
        )
    ids, junction = world.lanes.index, world.junction
    fresh = world.empty_state(1)[0]
    k = len(vehicles)
    routes, positions = [], []
    for v in vehicles:
        destination = junction.ego_route[-1] if v is u.vehicle else v.destination_lane
        full = _full_route(junction, list(v.route or []), destination)
        routes.append([ids[lane] for lane in full])
        positions.append(ROUTE - len(v.route or []))
    columns = {
        "x": [v.position[0] for v in vehicles],
        "y": [v.position[1] for v in vehicles],
        "heading": [v.heading for v in vehicles],
        "speed": [v.speed for v in vehicles],
        "target_speed": [v.target_speed for v in vehicles],
        "delta": [0.0] + [v.DELTA for v in vehicles[1:]],
        "crashed": [v.crashed for v in vehicles],
        "steering": [v.action["steering"] for v in vehicles],
        "accel": [v.action["acceleration"] for v in vehicles],
        "lane": [ids[v.lane_index] for v in vehicles],
        "target_lane": [ids[v.target_lane_index] for v in vehicles],
        "route": routes,
        "route_pos": positions,
        "yielding": [bool(getattr(v, "is_yielding", False)) for v in vehicles],
        "yield_to": [
            vehicles.index(v.yield_to) if getattr(v, "yield_to", None) in vehicles else -1
            for v in vehicles
        ],
    }
    for key, values in columns.items():
        fresh[key][:k] = torch.tensor(values, dtype=fresh[key].dtype, device=world.device)
    fresh["present"][k:] = False
    IntersectionWorld.park(fresh, ~fresh["present"])
    walker_columns = {
        "crosswalk": [_crosswalk_index(world, w.crosswalk) for w in walkers],
        "along": [w.along for w in walkers],
        "speed": [w.walking_speed for w in walkers],
        "forward": [w.forward for w in walkers],
        "wait": [w.wait for w in walkers],
        "x": [w.position[0] for w in walkers],
        "y": [w.position[1] for w in walkers],
        "heading": [w.heading for w in walkers],
        "v": [w.speed for w in walkers],
        "hit": [bool(getattr(w, "hit", False)) for w in walkers],
        "waits": [(w.waits + w.waits[-1:] * WAITS)[:WAITS] for w in walkers],
        "turns": [w.turns for w in walkers],
    }
    for key, values in walker_columns.items():
        field = fresh[f"walk_{key}"]
        values = torch.tensor(values, dtype=field.dtype, device=world.device)
        fresh[f"walk_{key}"] = values.reshape(field.shape)  # also a scene without pedestrians
    load_episode(fresh, env, vehicles, walkers)
    fresh["road_steps"] = int(u.road.steps)
    world.state[index] = fresh
    world.positions_changed()


def write_scene(world: IntersectionWorld, env, index: int = 0) -> None:
    """Put scene `index` of `world` into a highway-env T-intersection scenario (its surrounding
    vehicles are rebuilt; it must have as many pedestrians)."""
    u = env.unwrapped
    s = world.state[index].to("cpu")
    names = {i: lane for lane, i in world.lanes.index.items()}
    walkers = u.road.pedestrians
    if len(walkers) != world.walkers:
        raise ValueError(f"the scene has {len(walkers)} pedestrians, the world {world.walkers}")
    ego = u.vehicle
    vehicles = [ego]
    for i in range(1, world.n):
        if bool(s["present"][i]):
            vehicles.append(YieldingVehicle(u.road, [0.0, 0.0]))
    columns = [i for i in range(world.n) if bool(s["present"][i])]
    for v, i in zip(vehicles, columns, strict=True):
        route = [names[int(lane)] for lane in s["route"][i]]
        v.position = torch.stack([s["x"][i], s["y"][i]]).double().numpy()
        v.heading, v.speed = float(s["heading"][i]), float(s["speed"][i])
        v.target_speed = float(s["target_speed"][i])
        v.crashed = bool(s["crashed"][i])
        v.route = route[int(s["route_pos"][i]) :]
        v.lane_index = names[int(s["lane"][i])]
        v.lane = u.road.network.get_lane(v.lane_index)
        v.target_lane_index = names[int(s["target_lane"][i])]
        v.action = {"steering": float(s["steering"][i]), "acceleration": float(s["accel"][i])}
        if v is not ego:
            v.DELTA = float(s["delta"][i])
            v.enable_lane_change = False
            v.destination_lane = route[-1]
            v.is_yielding = bool(s["yielding"][i])
            v.yield_timer = 0
    for v, i in zip(vehicles, columns, strict=True):
        partner = int(s["yield_to"][i])
        if partner in columns:
            v.yield_to = vehicles[columns.index(partner)]
    u.road.vehicles = vehicles
    for w, j in zip(walkers, range(world.walkers), strict=True):
        w.crosswalk = u.crosswalks[int(s["walk_crosswalk"][j])]
        w.along, w.walking_speed = float(s["walk_along"][j]), float(s["walk_speed"][j])
        w.forward, w.wait = bool(s["walk_forward"][j]), float(s["walk_wait"][j])
        w.position = torch.stack([s["walk_x"][j], s["walk_y"][j]]).double().numpy()
        w.heading, w.speed = float(s["walk_heading"][j]), float(s["walk_v"][j])
        w.waits, w.turns = s["walk_waits"][j].tolist(), int(s["walk_turns"][j])
    write_episode(s, env)
    u.road.steps = int(s["road_steps"])
