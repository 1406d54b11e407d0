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
    """Check the trajectories of a saved pareto.json (its refinements, ART-SCP and CVX-SCP; --all:
    the ART rollouts and relaxations too) or one `tradespace solve --json` trajectory, independently
    of the file's own verdicts: every burn within the scenario's u_max, a stored Δv that its controls
    give, and a flight through two-body + J2 from osculating states that ends on the waypoint
    (10 m, 0.01 m/s) and is passively safe. Per trajectory: the terminal miss, the largest burn and
    the smallest drift margins, then each failed check. Exit code 0 when every refinement (a solve
    file: its trajectory, whatever its method) passes, 1 when one fails a check, 2 for a malformed
    file or another format or version."""
    from tradespace.mission import verify

    done = verify.verify(verify.read(args.file, everything=args.all))
    claimed = [v for v in done if v.trajectory.refined]
    if args.json:
        print_json([v.to_dict() for v in done])
    else:
        print(
            f"{'trajectory':<18} {'N':>3} {'miss m':>8} {'v miss m/s':>11} {'max burn m/s':>12} "
            f"{'margin m':>9} {'KOZ margin m':>13}  result"
        )
        for v in done:
            print(_row(v))
        for v in claimed:
            for _, message in v.failures:
                print(f"  {v.trajectory.label}: {message}")
        noun = "refined" if all(v.trajectory.source == "study" for v in done) else "checked"
        bad = sum(not v.passed for v in claimed)
        verdict = (
            "none claims passive safety (no refinement)"
            if not claimed
            else f"all {len(claimed)} {noun} passively safe, on the waypoint and within u_max"
            if not bad
            else f"{bad} of {len(claimed)} {noun} fail a check"
        )
        print(f"{len(done)} flown through two-body + J2: {verdict}")
    return 0 if all(v.passed for v in claimed) else 1


def _row(v) -> str:
    """One trajectory's line of the table (dashes where it was not flown)."""
    f, tr = v.flown, v.trajectory

    def num(value, fmt: str, width: int) -> str:
        return f"{'-':>{width}}" if f is None else f"{value:>{width}{fmt}}"

    if v.passed:
        result = "safe"
    else:
        names = ", ".join(v.failed_checks)
        head = "NOT SAFE" if not v.safe else "FAILS"
        result = f"{head}: {names}" if tr.refined else f"fails (no claim): {names}"
    return (
        f"{tr.label:<18} {tr.problem.n_steps:>3} "
        f"{num(f and f.terminal_miss_m, '.2f', 8)} {num(f and f.terminal_velocity_miss_mps, '.4f', 11)} "
        f"{v.max_burn_mps:>12.3f} {num(f and f.min_drift_margin_m, '.1f', 9)} "
        f"{num(f and f.koz_margin_m, '.1f', 13)}  {result}"
    )
