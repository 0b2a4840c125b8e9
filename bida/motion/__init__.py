"""The lower level (paper Sec. III-A.3): Frenet lattice planner and kinematic-bicycle MPC, and
the closed loop that drives a scenario's ego with them (``python -m bida.motion closed-loop|plot``
in :mod:`bida.motion.__main__`)."""

from bida.motion.config import LatticeConfig, MotionConfig, MPCConfig, load_motion_config
from bida.motion.frenet import ReferencePath
from bida.motion.lattice import FrenetState, LatticePlanner, PlanResult, RoadUsers, Trajectory
from bida.motion.mpc import MPC, MPCResult

__all__ = [
    "MPC",
    "FrenetState",
    "LatticeConfig",
    "LatticePlanner",
    "MPCConfig",
    "MPCResult",
    "MotionConfig",
    "PlanResult",
    "ReferencePath",
    "RoadUsers",
    "Trajectory",
    "load_motion_config",
]
