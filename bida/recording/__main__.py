"""Record a search episode through the planner + MPC and draw one of its decisions.

``python -m bida.recording --out x.rrd [--png x.png] [config overrides]``
"""

from __future__ import annotations

from pathlib import Path

from bida.cli import Parser, count, one_line_errors
from bida.config import Method, compose
from bida.errors import require
from bida.plot.decision import draw_decision
from bida.recording.episode import record_search_episode


@one_line_errors
def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, record the episode, write the ``.rrd`` (and the PNG)."""
    parser = Parser(
        prog="python -m bida.recording",
        description=__doc__.splitlines()[0],
        epilog="Other arguments are config overrides, e.g. env=highway method=bida checkpoint=DIR",
    )
    parser.add_argument("--seed", type=count(0), default=0)
    parser.add_argument("--decisions", type=count(1), default=6)
    parser.add_argument("--out", type=Path, required=True, help="the .rrd to write")
    parser.add_argument("--png", type=Path, help="draw one decision here")
    parser.add_argument("--decision", type=int, default=-1, help="which decision to draw")
    args, overrides = parser.parse_known_args(argv)
    cfg = compose(["method=mcts", *overrides])
    require(
        cfg.method in (Method.bida, Method.mcts),
        "method",
        f"a recording shows a search's tree: method=bida or mcts, not {cfg.method}",
    )
    recorder = record_search_episode(cfg, args.out, args.seed, args.decisions)
    print(f"wrote {args.out} ({len(recorder.decisions)} decisions)")
    if args.png is not None:
        decisions = len(recorder.decisions)
        require(
            -decisions <= args.decision < decisions,
            "--decision",
            f"the episode has {decisions} decisions, there is no decision {args.decision}",
        )
        draw_decision(recorder.decisions[args.decision], args.png)
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
