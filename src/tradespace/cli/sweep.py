"""``tradespace sweep``: the targets of a catalog ranked by predicted Δv over flight time."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from tradespace.atomic import atomic_write_text, output_directory, record_own, remove_own
from tradespace.cli.args import (
    MAX_TARGETS,
    CliError,
    add_boundary_options,
    add_fidelity_option,
    add_flight_time_options,
    add_workers_options,
    final_from_args,
    flight_times,
    integer,
    start_from_args,
)
from tradespace.cli.common import load_model, shipped, warn


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="rank catalog targets by predicted Δv over flight time",
        description=run.__doc__,
    )
    p.add_argument(
        "--catalog", required=True, metavar="FILE", help="TLE/3LE text or OMM (CSV, XML) catalog"
    )
    p.add_argument(
        "--a-range",
        nargs=2,
        type=float,
        metavar=("KM", "KM"),
        help="keep targets with LOW < a < HIGH, km (default: the trained range 6500 11000)",
    )
    p.add_argument(
        "--e-range",
        nargs=2,
        type=float,
        metavar=("E", "E"),
        help="keep targets with LOW < e < HIGH (default: the trained range 0.001 0.35)",
    )
    p.add_argument(
        "--name",
        metavar="PATTERN",
        help="keep names matching a glob, case-insensitive (e.g. '*DEB*')",
    )
    p.add_argument(
        "--limit",
        type=integer("--limit", MAX_TARGETS),
        default=None,
        metavar="K",
        help=f"only the first K matching targets, in catalog order (1 to {MAX_TARGETS:,})",
    )
    add_boundary_options(p)
    add_flight_time_options(
        p,
        shortest="shortest flight time, h (default 4.16)",
        longest="longest flight time, h (default 6.0)",
        count="flight times per target (default 6)",
    )
    p.add_argument(
        "--refine",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="refine every rollout with SCvx* and rank by the converged Δv (default: no)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="elliptic checkpoint directory (default: the shipped models/elliptic)",
    )
    p.add_argument(
        "--precision",
        choices=["fp32", "bf16"],
        default="fp32",
        help="ART arithmetic: fp32 (default) or bf16 autocast (faster on CPUs with AMX)",
    )
    add_workers_options(p)
    p.add_argument(
        "--out",
        default="tradespace-sweep",
        help="directory for sweep.csv and sweep.png (default ./tradespace-sweep)",
    )
    p.add_argument(
        "--show",
        type=integer("--show", MAX_TARGETS, low=0),
        default=10,
        help=f"rows of the ranking to print, 0 to {MAX_TARGETS:,} (default 10)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="allow ranges outside the model's trained range (with a warning)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_fidelity_option(
        p,
        default=None,
        note="the default with --refine; without, c₁ counts the rollout's "
        "violations on the LTV model it was rolled out on",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Rank the targets of a catalog by the Δv ART predicts over a range of flight times (same
    relative boundary conditions for every target); parallel over targets; CSV and a plot."""
    from tradespace.mission.catalog import filter_entries, read_catalog
    from tradespace.mission.sweep import SweepSpec, plot, sweep, validate, write_csv, write_html

    if args.initial_rtn is not None:
        raise CliError(
            "--initial-rtn depends on the target's orbit; a sweep takes --initial-elements or --initial-roe"
        )
    model_dir = Path(args.model) if args.model else shipped("elliptic")
    ckpt = load_model(model_dir, "elliptic")
    a_range = tuple(args.a_range) if args.a_range else ckpt.trained_range.a_km
    e_range = tuple(args.e_range) if args.e_range else ckpt.trained_range.e
    for what, (lo, hi) in (("--a-range", a_range), ("--e-range", e_range)):
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
            raise CliError(f"{what}: need LOW < HIGH, got {lo:g} {hi:g}")
    catalog = read_catalog(args.catalog)
    entries = filter_entries(
        catalog.entries,
        a_range_m=(a_range[0] * 1e3, a_range[1] * 1e3),
        e_range=e_range,
        name_pattern=args.name,
    )[: args.limit]
    if not entries:
        raise CliError(
            f"no target in {args.catalog} matches a in {a_range[0]:g}..{a_range[1]:g} km, "
            f"e in {e_range[0]:g}..{e_range[1]:g}" + (f", name {args.name!r}" if args.name else "")
        )
    spec = SweepSpec(
        start_from_args(args, None),
        final_from_args(args),
        *flight_times(args),
        args.count,
        refine=args.refine,
        fidelity=args.fidelity,
    )
    warn(validate(spec, ckpt, a_range, e_range, entries, args.force))
    _report_skipped(catalog, args)
    with output_directory(args.out) as out:
        skipped = out / "skipped.txt"
        if catalog.errors:
            atomic_write_text(
                skipped, "".join(f"{args.catalog}:{e.line}: {e.reason}\n" for e in catalog.errors)
            )
            record_own(skipped)
        elif not remove_own(skipped):  # an earlier sweep's list describes another run
            warn(
                [f"{skipped} was not written by tradespace, or was changed since: left as it is"],
                "this sweep skipped no catalog records",
            )
        result = sweep(
            entries,
            spec,
            str(model_dir),
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet,
            precision=args.precision,
        )
        csv_path = write_csv(result, out / "sweep.csv")
        png = plot(result, out / "sweep.png")
        page = write_html(result, png, out / "sweep.html")
    print(
        f"{len(result.targets)} targets from {args.catalog} ({catalog.format}, {len(catalog.entries)} read, "
        f"{len(catalog.errors)} skipped) × {len(result.targets[0].tof_h) if result.targets else 0} flight times "
        f"in {result.elapsed_s:.1f} s on {result.workers}"
    )
    print(
        f"{'rank':>4} {'NORAD':>6} {'name':24s} {'a [km]':>8} {'e':>7} {'best Δv':>8} {'at t_f':>7}"
    )
    for rank, t in enumerate(result.targets[: args.show], 1):
        dv, tof = t.best()
        print(
            f"{rank:4d} {t.norad_id:6d} {t.name[:24]:24s} {t.a_km:8.1f} {t.e:7.4f} {dv:8.3f} {tof:6.2f}h"
            + ("" if t.status == "ok" else f"  {t.status}")
        )
    print(f"ranking: {csv_path}; plot: {png}; interactive: {page}")
    return 0


def _report_skipped(catalog, args: argparse.Namespace) -> None:
    """On stderr: the first five malformed records of the catalog, then how many more were skipped."""
    malformed = [e for e in catalog.errors if e.kind == "malformed"]
    for err in malformed[:5]:
        print(f"tradespace: skipped {args.catalog}:{err.line}: {err.reason}", file=sys.stderr)
    others = len(catalog.errors) - min(len(malformed), 5)
    if others:
        print(
            f"tradespace: skipped {others} {'more ' if malformed else ''}records (malformed, superseded element sets, "
            f"or orbits the models cannot fly; all listed in {args.out}/skipped.txt)",
            file=sys.stderr,
        )
