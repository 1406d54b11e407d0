"""``tradespace dataset generate | aggregate | info``: training datasets made, relabelled, summarized."""

from __future__ import annotations

import argparse
import sys

from tradespace.cli.args import (
    MAX_INSTANCES,
    MAX_SHARDS,
    Parser,
    add_workers_options,
    integer,
    seed,
)
from tradespace.cli.common import print_json
from tradespace.fidelity import DEFAULT_FIDELITY, PAPER_FIDELITY

RESUME_HINT = "finished shards are saved in {out}; rerun the same command to resume"


def add_parser(sub) -> None:
    p = sub.add_parser("dataset", help="generate and inspect training datasets")
    dsub = p.add_subparsers(
        dest="dataset_command", metavar="ACTION", parser_class=Parser, required=True
    )
    g = dsub.add_parser(
        "generate",
        help="solve N instances (CVX + SCP), sharded and resumable",
        description=generate.__doc__,
    )
    g.add_argument("--scenario", choices=["leo", "elliptic"], required=True)
    g.add_argument(
        "--count",
        type=integer("--count", MAX_INSTANCES),
        required=True,
        help=f"number of instances (ids 0..N-1), 1 to {MAX_INSTANCES:,}, in at most {MAX_SHARDS:,} "
        "shards",
    )
    g.add_argument("--out", required=True, help="dataset directory (created; rerun to resume)")
    g.add_argument(
        "--seed", type=seed("--seed"), default=0, help="sampler seed, 0 to 2^63 - 1 (default 0)"
    )
    add_workers_options(g)
    g.add_argument(
        "--shard-size",
        type=integer("--shard-size", MAX_SHARDS),
        default=100,
        help=f"instances per shard file, 1 to {MAX_SHARDS:,} (default 100)",
    )
    g.add_argument(
        "--fidelity",
        choices=[PAPER_FIDELITY, DEFAULT_FIDELITY],
        default=PAPER_FIDELITY,
        help="the model the SCvx* labels are solved on: linear, the paper's LTV model with safety at its "
        "30 drift samples (default; the shipped models' data), or mean-j2, the exact secular-J2 "
        "model with safety on the dense drift epochs, as refinement uses",
    )
    g.add_argument(
        "--chiefs",
        choices=["grid", "continuous"],
        default="grid",
        help="elliptic chiefs: grid, the paper's table (default), or continuous, drawn over the same "
        "ranges without the grid (e half log-uniform: the near-circular orbits of catalogs)",
    )
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=generate, resume_hint=RESUME_HINT)
    a = dsub.add_parser(
        "aggregate",
        help="relabel a dataset with a model's ART-SCP (data aggregation)",
        description=aggregate.__doc__,
    )
    a.add_argument(
        "--data", required=True, help="source dataset directory (tradespace dataset generate)"
    )
    a.add_argument(
        "--model",
        required=True,
        help="checkpoint directory whose rollouts warm-start the refinements",
    )
    a.add_argument("--out", required=True, help="new dataset directory (created; rerun to resume)")
    add_workers_options(a)
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(func=aggregate, resume_hint=RESUME_HINT)
    i = dsub.add_parser("info", help="summary of a dataset", description=info.__doc__)
    i.add_argument("dir", help="dataset directory")
    i.add_argument("--json", action="store_true", help="machine-readable summary")
    i.set_defaults(func=info)


def generate(args: argparse.Namespace) -> int:
    """Generate (or resume) a dataset: CVX and CVX-initialized SCvx* for each sampled instance."""
    from tradespace import dataset

    report = dataset.generate(
        args.scenario,
        args.count,
        args.out,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        shard_size=args.shard_size,
        progress=not args.quiet,
        fidelity=args.fidelity,
        chiefs=args.chiefs,
    )
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    failed = ", ".join(f"{k}: {v}" for k, v in sorted(report.failed.items())) or "none"
    print(
        f"{report.out}: {report.done_shards}/{report.total_shards} shards, {report.kept} instances kept "
        f"(SCP converged); not kept by status: {failed}; {report.elapsed_s:.1f} s"
    )
    return 0


def aggregate(args: argparse.Namespace) -> int:
    """Relabel a dataset with a model's own refinements (data aggregation): each instance's SCP label
    becomes the cheaper converged of the stored CVX-SCP one and SCvx* from the model's rollout."""
    from tradespace import dataset
    from tradespace.model.aggregate import aggregate

    report = aggregate(
        args.data,
        args.model,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.quiet,
    )
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    labels = dataset.info(report.out)["label_from"]
    print(
        f"{report.out}: {report.done_shards}/{report.total_shards} shards of {args.data} relabelled with "
        f"{args.model}; labels refined from CVX {labels.get('cvx', 0)}, from ART {labels.get('art', 0)}; "
        f"{report.elapsed_s:.1f} s"
    )
    return 0


def info(args: argparse.Namespace) -> int:
    """Summarize a dataset: counts, failures by status, horizons, c_1 histogram, costs."""
    from tradespace import dataset

    summary = dataset.info(args.dir)
    if args.json:
        return print_json(summary)
    chiefs = (
        f"{summary['chiefs']} chiefs, " if summary["scenario"] == "elliptic" else ""
    )  # LEO has one chief
    print(
        f"{summary['directory']}: scenario {summary['scenario']}, seed {summary['seed']}, "
        f"labels solved on {summary['fidelity']}, {chiefs}"
        f"{summary['instances']} instances kept of {summary['attempted']} attempted "
        f"({summary['requested']} requested, {summary['shards']} shards)"
    )
    if summary["aggregated"]:
        agg = summary["aggregated"]
        print(
            f"  aggregated: {agg['data']} relabelled with {agg['model']} (weights {agg['weights_sha256'][:12]}…); "
            f"SCP labels refined from {summary['label_from']}"
        )
    print(f"  not kept by status: {summary['failed'] or 'none'}")
    print(f"  splits: {summary['splits']}")
    print(f"  horizon N: {summary['n_steps']}")
    print(f"  CVX c1 histogram: {summary['cvx_c1']}")
    for key, label in [
        ("cvx_cost_mps", "CVX cost"),
        ("scp_cost_mps", "SCP cost"),
        ("scp_minus_cvx_cost_mps", "SCP − CVX"),
        ("scp_iterations", "SCP iterations"),
    ]:
        st = summary[key]
        if st:
            print(
                f"  {label:15s} mean {st['mean']:.4g}  median {st['median']:.4g}  min {st['min']:.4g}  "
                f"max {st['max']:.4g}"
            )
    return 0
