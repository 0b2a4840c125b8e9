"""A recorded search episode: the search decides, the planner + MPC drive, a
:class:`~bida.recording.recorder.Recorder` writes the ``.rrd``.

Apart from the recorder because it needs the decision-makers (:mod:`bida.deciders`), which the
recorder itself, used by :mod:`bida.evaluate` for any decision-maker, does not.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from bida.deciders import make_decider
from bida.envs.make import make_scenario
from bida.motion.closed_loop import LowerLevel
from bida.recording.recorder import Recorder


def record_search_episode(
    cfg: DictConfig, path: Path, seed: int = 0, decisions: int = 4
) -> Recorder:
    """Record up to `decisions` decisions of the search ``cfg.method`` (``bida`` or ``mcts``, as
    ``bida.evaluate`` runs it) driving the ego through the planner + MPC; the closed recorder
    keeps its snapshots."""
    decide = make_decider(cfg)
    env = make_scenario(cfg)
    obs, _ = env.reset(seed=seed)
    lower = LowerLevel(OmegaConf.to_object(cfg.motion))
    lower.attach(env, seed)
    recorder = Recorder(path, env, lower)
    for _ in range(decisions):
        action = decide(env, obs)
        recorder.decision(decide.last.tree.export(decide.last.action), action)
        obs, _, terminated, truncated, info = env.step(action)
        recorder.step(env, info, lower)
        if terminated or truncated:
            break
    recorder.close()
    env.close()
    return recorder
