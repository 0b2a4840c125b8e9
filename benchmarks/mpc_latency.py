"""Time per call of the lattice planner and the MPC, against an unwarmed IPOPT solve.

Records the MPC calls (state, reference, previous controls) of closed-loop highway episodes of the
rule-based decision-maker, then replays the same sequence with the configured solver (warm-started,
an unchanged problem's solution reused) and, solving every call: the configured solver, the same
SQP with the other QP solver (HPIPM or qrqp), IPOPT warm-started and IPOPT cold (built once, every
call from the reference as initial guess), all in this run. Prints the mean, p50 and p99 per call
and the ratios to cold IPOPT. Then the lattice planner per plan in the same episodes with each
prediction of the others (``motion.prediction``: interactive, the default, against cv as its peer).
Last, for the closed loop on a batched world, the solver mapped over ``--scenes`` scenes (CasADi's
``Function.map``, serial: one call solves every scene's problem) against one call per scene, on the
same calls in groups of that size, each from its reference (cold, so both start alike).

    python benchmarks/mpc_latency.py [--episodes 2] [--scenario highway|intersection] [--scenes 16]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from bida.baselines.rule import rule_episodes
from bida.motion.closed_loop import LowerLevel
from bida.motion.config import QPSolver, load_motion_config
from bida.motion.mpc import MPC


def replay(mpc: MPC, calls: list, period: float, warm: bool) -> np.ndarray:
    """Seconds per call of `mpc` on the recorded `calls`, in order."""
    mpc.reset()
    times = []
    for state, reference, previous in calls:
        start = time.perf_counter()
        mpc.solve(state, reference, previous, period=period, warm=warm)
        times.append(time.perf_counter() - start)
    return np.array(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--scenario", choices=("highway", "intersection"), default="highway")
    parser.add_argument("--scenes", type=int, default=16)
    args = parser.parse_args()
    cfg = load_motion_config()
    traces = rule_episodes(args.scenario, args.episodes, seed=0, motion=cfg)
    lower = LowerLevel(cfg)
    calls = []
    for trace in traces:
        for i, step in enumerate(trace.steps):
            plan = next((p for p in reversed(trace.plans) if p.t[0] <= step.t + 1e-9), None)
            if plan is None or step.fallback:
                continue
            before = trace.steps[i - 1] if i else None
            previous = (before.acceleration, before.steering) if before else (0.0, 0.0)
            state = np.array([step.x, step.y, step.heading, step.speed])
            calls.append((state, plan.reference(step.t + lower.steps, Vehicle.LENGTH), previous))
    period = 0.05

    def solving_every_call(**overrides) -> MPC:
        return MPC(load_motion_config(mpc={**overrides, "reuse_tolerance": None}).mpc)

    other_qp = next(q for q in QPSolver if q != cfg.mpc.qpsol)
    ipopt = solving_every_call(solver="ipopt", max_iter=100)
    timings = {
        f"{cfg.mpc.solver} + {cfg.mpc.qpsol} (configured)": replay(
            lower.mpc, calls, period, warm=True
        ),
        "the same, every call solved": replay(solving_every_call(), calls, period, warm=True),
        f"{cfg.mpc.solver} + {other_qp}, every call solved": replay(
            solving_every_call(qpsol=other_qp), calls, period, warm=True
        ),
        "ipopt warm, every call solved": replay(ipopt, calls, period, warm=True),
        "ipopt cold": replay(ipopt, calls, period, warm=False),
    }
    baseline = timings["ipopt cold"]
    print(
        f"{len(calls)} MPC calls (N={cfg.mpc.horizon}, dt={cfg.mpc.dt}) from {len(traces)} "
        f"closed-loop {args.scenario} episodes"
    )
    for name, t in timings.items():
        p50, p99 = np.percentile(t, [50, 99])
        b50, b99 = np.percentile(baseline, [50, 99])
        print(
            f"  {name:36s} mean {1e3 * t.mean():6.3f} ms ({baseline.mean() / t.mean():5.2f}x"
            f" faster than ipopt cold)  p50 {1e3 * p50:6.3f} ms ({b50 / p50:5.2f}x)"
            f"  p99 {1e3 * p99:6.3f} ms ({b99 / p99:5.2f}x)"
        )
    lateral = np.abs(np.concatenate([t.column("lateral_error") for t in traces]))
    fallbacks = sum(int(t.column("fallback").sum()) for t in traces)
    print(
        f"tracking: lateral error RMS {1e3 * np.sqrt(np.mean(lateral**2)):.2f} mm, max "
        f"{1e3 * lateral.max():.2f} mm; MPC fallback steps {fallbacks} of {len(lateral)}"
    )
    cv = rule_episodes(
        args.scenario, args.episodes, seed=0, motion=load_motion_config(prediction="cv")
    )
    decision = 1e3 / 2  # one decision period at 2 Hz [ms]
    plans = {}
    for name, runs in ((f"{cfg.prediction} (configured)", traces), ("cv", cv)):
        plans[name] = np.concatenate([t.plan_ms for t in runs])
        p50, p99 = np.percentile(plans[name], [50, 99])
        print(
            f"lattice planner, {name}, {len(plans[name])} plans: p50 {p50:.2f} ms "
            f"({p50 / decision:.3f} of a decision period), p99 {p99:.2f} ms ({p99 / decision:.3f})"
        )
    configured, peer = (np.median(p) for p in plans.values())
    print(f"lattice planner: {cfg.prediction} / cv = {configured / peer:.2f}x per plan (p50)")
    mapped_against_per_scene(lower.mpc, calls, period, args.scenes)


def mapped_against_per_scene(mpc: MPC, calls: list, period: float, scenes: int) -> None:
    """The solver mapped over `scenes` problems per call against one call per problem."""
    groups = [calls[i : i + scenes] for i in range(0, len(calls) - scenes + 1, scenes)]
    problems = [
        [
            mpc.arguments(state, np.array(ref), previous, period, warm=False)
            for state, ref, previous in g
        ]
        for g in groups
    ]
    mapped = mpc.solver.map(scenes)
    per_scene, together, gap = 0.0, 0.0, 0.0
    for group in problems:
        start = time.perf_counter()
        alone = [np.asarray(mpc.solver(**a)["x"]).ravel() for a in group]
        per_scene += time.perf_counter() - start
        stacked = {k: np.stack([a[k] for a in group], axis=1) for k in group[0]}
        start = time.perf_counter()
        joint = np.asarray(mapped(**stacked)["x"])
        together += time.perf_counter() - start
        gap = max(gap, float(np.abs(joint - np.stack(alone, axis=1)).max()))
    n = len(problems) * scenes
    print(
        f"MPC over {scenes} scenes, {n} problems: per scene {1e3 * per_scene / n:.3f} ms, mapped "
        f"{1e3 * together / n:.3f} ms per problem: mapped / per scene = "
        f"{together / per_scene:.2f}x (largest difference in the solutions {gap:.1e})"
    )


if __name__ == "__main__":
    main()
