"""``tradespace export``: one saved trajectory as CCSDS OEM ephemerides and a maneuver plan."""

from __future__ import annotations

import argparse

from tradespace.atomic import output_directory
from tradespace.cli.args import hours, number


def add_parser(sub) -> None:
    p = sub.add_parser(
        "export",
        help="a saved trajectory as CCSDS OEM ephemerides and a maneuver plan",
        description=run.__doc__,
    )
    p.add_argument("file", help="a pareto.json written by `tradespace pareto`")
    p.add_argument(
        "--tof",
        type=hours("--tof"),
        required=True,
        metavar="H",
        help="the flight time, h (as in the table)",
    )
    p.add_argument(
        "--method",
        choices=["art-scp", "cvx-scp", "art", "cvx"],
        default="art-scp",
        help="which trajectory at that flight time (default art-scp)",
    )
    p.add_argument(
        "--epoch",
        metavar="ISO_UTC",
        default=None,
        help="UTC epoch of the study's t = 0 (default: the study's, from its catalog element set)",
    )
    p.add_argument(
        "--step",
        type=step_seconds("--step"),
        default=60.0,
        metavar="S",
        help="ephemeris step, s, 0.1 to 3600 (default 60; the largest step not above it that divides the "
        "burn interval; at most 200,000 samples)",
    )
    p.add_argument(
        "--out",
        default="tradespace-export",
        help="directory for the files (default ./tradespace-export)",
    )
    p.set_defaults(func=run)


def step_seconds(what: str):
    """An argparse type: an ephemeris step in [MIN_STEP_S, MAX_STEP_S] s (``pareto --export-step``
    can use it too)."""
    from tradespace.mission.export import MAX_STEP_S, MIN_STEP_S

    return number(float, what, low=MIN_STEP_S, high=MAX_STEP_S, low_inclusive=True)


def run(args: argparse.Namespace) -> int:
    """Export one trajectory of a saved pareto.json for other tools: the servicer's and the target's
    ephemerides as CCSDS OEM (KVN and XML, GCRF, UTC) flown through two-body + J2, and the maneuver
    plan (maneuvers.csv: UTC epoch, Δv in RTN and GCRF, m/s)."""
    from tradespace.mission import export

    choice, epoch = export.prepare(
        args.file, args.tof / 3600, args.method, args.epoch, args.step
    )  # every check before any directory
    with output_directory(args.out) as out:
        files = export.export(choice, epoch, out, args.step)
    for f in files:
        print(f)
    return 0
