"""``tradespace verify``: saved trajectories flown through two-body + J2, with a safety verdict."""

from __future__ import annotations

import argparse

from tradespace.cli.common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser(
        "verify",
        help="fly saved trajectories (pareto.json or solve --json) through two-body + J2",
        description=run.__doc__,
    )
    p.add_argument(
        "file", help="a pareto.json, or a trajectory JSON from `tradespace solve --json`"
    )
    p.add_argument(
        "--all",
        action="store_true",
        help="a study's ART rollouts and relaxations too (they make no "
        "safety claim, so they do not count for the exit code)",
    )
    p.add_argument(
        "--json", action="store_true", help="print the flights as JSON instead of the table"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Fly the refined trajectories of a saved pareto.json (ART-SCP and CVX-SCP; --all: ART and CVX
    too), or one `tradespace solve --json` trajectory, through two-body + J2 from osculating states:
    per trajectory the terminal miss and the smallest drift margins. Exit code 0 when every flown
    trajectory is passively safe, 1 when one is not."""
    from tradespace.mission import verify

    done = verify.verify(verify.read(args.file, everything=args.all))
    if args.json:
        print_json([v.to_dict() for v in done])
    else:
        print(
            f"{'trajectory':<18} {'N':>3} {'miss m':>8} {'margin m':>9} {'KOZ margin m':>13}  result"
        )
        for v in done:
            f = v.flown
            print(
                f"{v.trajectory.label:<18} {v.trajectory.problem.n_steps:>3} {f.terminal_miss_m:>8.2f} "
                f"{f.min_drift_margin_m:>9.1f} {f.koz_margin_m:>13.1f}  {'safe' if v.safe else 'NOT SAFE' if v.trajectory.refined else 'enters (no safety claim)'}"  # noqa: E501
            )
        refined = [v for v in done if v.trajectory.refined]
        bad = sum(not v.safe for v in refined)
        verdict = (
            "none claims passive safety (no refinement)"
            if not refined
            else f"all {len(refined)} refined passively safe"
            if not bad
            else f"{bad} of {len(refined)} refined enter a keep-out or approach sphere"
        )
        print(f"{len(done)} flown through two-body + J2: {verdict}")
    return 0 if all(v.safe for v in done if v.trajectory.refined) else 1
