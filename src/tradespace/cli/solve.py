"""``tradespace solve``: one sampled instance of a scenario, by one method."""

from __future__ import annotations

import argparse

from tradespace.cli.args import CliError, add_fidelity_option, number, seed
from tradespace.cli.common import load_model, print_json

MAX_STEPS = (
    500  # a horizon beyond this is a typo, not a mission: refuse it instead of running for hours
)
SOLVE_METHODS = {
    "cvx": "cvx",
    "scp": "cvx_scp",
    "art": "art",
    "art-scp": "art_scp",
}  # CLI name → pipeline's


def add_parser(sub) -> None:
    p = sub.add_parser(
        "solve", help="solve one scenario instance (cvx or scp)", description=run.__doc__
    )
    p.add_argument(
        "--scenario", choices=["leo", "elliptic"], required=True, help="the paper's scenario"
    )
    p.add_argument(
        "--seed", type=seed("--seed"), default=0, help="sampler seed, 0 to 2^63 - 1 (default 0)"
    )
    p.add_argument(
        "--index",
        type=seed("--index"),
        default=0,
        help="instance index, 0 to 2^63 - 1 (default 0)",
    )
    p.add_argument(
        "--steps",
        type=number(int, "--steps", 2, MAX_STEPS, low_inclusive=True),
        default=None,
        help=f"horizon N in steps of the scenario's Δt, 2 to {MAX_STEPS} (default: the sampled one)",
    )
    p.add_argument(
        "--method",
        choices=["cvx", "scp", "art", "art-scp"],
        required=True,
        help="cvx: convex relaxation without safety; scp: SCvx* from the CVX solution; art: the "
        "transformer's rollout; art-scp: SCvx* from the rollout",
    )
    p.add_argument(
        "--model",
        default=None,
        help="checkpoint directory for art/art-scp (default: models/<scenario>)",
    )
    p.add_argument(
        "--json", action="store_true", help="full result as JSON (states m, controls m/s)"
    )
    add_fidelity_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Solve one sampled instance of a scenario: the convex relaxation (cvx), SCvx* from it (scp),
    the ART rollout of the shipped model (art), or SCvx* from the rollout (art-scp)."""
    from tradespace import scenarios
    from tradespace.mission import pipeline

    ckpt = load_model(args.model, args.scenario) if args.method.startswith("art") else None
    problem = scenarios.sample(args.scenario, seed=args.seed, index=args.index, n_steps=args.steps)
    if ckpt is not None:
        ckpt.config.check_horizon(problem.n_steps, problem.dt, what="--steps")
    stages = pipeline.Stages(
        art_scp=args.method == "art-scp", cvx_scp=args.method == "scp", fidelity=args.fidelity
    )
    (o,) = pipeline.run([problem], ckpt, stages).outcomes
    if o.error:
        raise CliError(f"scenario {args.scenario} index {args.index}: {o.error}")
    name = SOLVE_METHODS[args.method]
    shown = args.method if o.result(name) is not None else "cvx"  # CVX failed: nothing after it ran
    sol, c1 = getattr(o, SOLVE_METHODS[shown]), o.result(SOLVE_METHODS[shown]).c1
    if args.json:
        return print_json(
            {
                "scenario": args.scenario,
                "seed": args.seed,
                "index": args.index,
                "n_steps": problem.n_steps,
                "tof_s": problem.tof,
                "problem": problem.to_dict(),
                **sol.to_dict(),
                "method": shown,
                "violations": c1,
            }
        )
    print(
        f"scenario {args.scenario}  seed {args.seed}  index {args.index}  N = {problem.n_steps}  "
        f"flight time {problem.tof / 3600:.2f} h  ({problem.kind} ROE)"
    )
    print(f"method    {shown}")
    print(
        f"status    {sol.status}"
        + (
            f"  (converged after {sol.iterations} iterations)"
            if sol.converged
            else f"  ({sol.iterations} iterations)"
            if args.method == "scp"
            else ""
        )
    )
    print(f"cost      {sol.cost:.4f} m/s  (Σ‖Δv‖)")
    print(
        f"violations c1 = {'n/a (no trajectory)' if c1 is None else c1} of {len(o.model.safety.steps)} "
        "constrained maneuvers"
    )
    print(f"runtime   {sol.runtime_s * 1e3:.1f} ms")
    return 0
