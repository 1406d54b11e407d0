"""``tradespace evaluate``: the paper's RQ1/RQ2 experiments, CVX-SCP against ART-SCP."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tradespace.cli.args import (
    MAX_INSTANCES,
    CliError,
    add_fidelity_option,
    add_workers_options,
    integer,
    number,
    seed,
)
from tradespace.cli.common import print_json, shipped


def add_parser(sub) -> None:
    p = sub.add_parser(
        "evaluate",
        help="RQ1/RQ2: CVX-SCP against ART-SCP on held-out test scenarios",
        description=run.__doc__,
    )
    p.add_argument(
        "--experiment",
        choices=["leo", "elliptic", "debris"],
        required=True,
        help="leo / elliptic: the scenario's sampler; debris: catalog objects as elliptic chiefs",
    )
    p.add_argument(
        "--count",
        type=integer("--count", MAX_INSTANCES),
        default=2000,
        help=f"test scenarios, 1 to {MAX_INSTANCES:,} (default 2000)",
    )
    p.add_argument(
        "--seed",
        type=seed("--seed"),
        default=1000,
        help="test-scenario seed, 0 to 2^63 - 1; must differ from the model's training seed "
        "(default 1000)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="checkpoint directory (default: models/leo for leo, models/elliptic otherwise)",
    )
    p.add_argument(
        "--catalog",
        metavar="FILE",
        default=None,
        help="TLE/3LE or OMM catalog (debris only; required)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="results directory (default ./tradespace-eval-<experiment>; "
        "rerun the same command to resume)",
    )
    add_workers_options(p)
    p.add_argument(
        "--monte-carlo",
        type=integer("--monte-carlo", MAX_INSTANCES, low=0),
        default=20,
        metavar="K",
        help="Monte Carlo check of the chance constraint on K converged ART-SCP solutions, 0 to "
        f"{MAX_INSTANCES:,} (default 20)",
    )
    p.add_argument(
        "--nonlinear",
        type=integer("--nonlinear", MAX_INSTANCES, low=0),
        default=20,
        metavar="K",
        help=f"fly K converged ART-SCP solutions through two-body + J2, 0 to {MAX_INSTANCES:,} "
        "(default 20)",
    )
    p.add_argument(
        "--mc-samples",
        type=number(int, "--mc-samples", 100, 10_000_000, low_inclusive=True),
        default=None,
        metavar="N",
        help="Monte Carlo samples per constrained maneuver, 100 to 10^7 (default 20000: a binomial "
        "standard error of 3.9e-4 at the risk level 0.003)",
    )
    p.add_argument(
        "--json", action="store_true", help="print the summary as JSON instead of the tables"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_fidelity_option(p)
    p.set_defaults(
        func=run, resume_hint="finished chunks are saved in {out}; rerun the same command to resume"
    )


def run(args: argparse.Namespace) -> int:
    """The paper's RQ1/RQ2 experiments: CVX-SCP against ART-SCP on test scenarios disjoint from
    training (leo, elliptic, or debris: catalog objects as chiefs); resumable, per-c1-bin summary,
    results.json and figures."""
    from tradespace.evaluation import SCENARIO_OF, EvaluationConfig, results_markdown
    from tradespace.evaluation import run as evaluate
    from tradespace.evaluation.tasks import MC_SAMPLES

    if args.experiment == "debris" and args.catalog is None:
        raise CliError(
            "--experiment debris needs --catalog FILE (TLE/3LE or OMM catalog of the debris objects)"
        )
    if args.experiment != "debris" and args.catalog is not None:
        raise CliError(f"--catalog is for --experiment debris, not {args.experiment}")
    model_dir = Path(args.model) if args.model else shipped(SCENARIO_OF[args.experiment])
    cfg = EvaluationConfig(
        args.experiment,
        args.count,
        Path(args.out or f"tradespace-eval-{args.experiment}"),
        model_dir,
        seed=args.seed,
        catalog=Path(args.catalog) if args.catalog else None,
        workers=args.workers,
        scheduler=args.scheduler,
        monte_carlo=args.monte_carlo,
        nonlinear=args.nonlinear,
        progress=not args.quiet,
        fidelity=args.fidelity,
        mc_samples=MC_SAMPLES if args.mc_samples is None else args.mc_samples,
    )
    res = evaluate(cfg)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    if args.json:
        return print_json(res.summary)
    print(results_markdown(res.summary), end="")
    per = res.summary.get("worker_seconds_per_scenario")
    print(
        f"\n{res.solved} scenarios solved now, {res.summary['scenarios'] - res.solved} from earlier chunks"
        + ("" if per is None else f"; {per:.2f} worker-s per scenario")
    )
    print(
        f"results: {res.out / 'results.json'}; figures: " + ", ".join(p.name for p in res.files[1:])
    )
    return 0
