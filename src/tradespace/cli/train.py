"""``tradespace train``: an ART model trained on a dataset directory."""

from __future__ import annotations

import argparse
import sys

from tradespace.cli.args import (
    MAX_OPTIMIZER_STEPS,
    MAX_SELECT_COUNT,
    add_fidelity_option,
    integer,
    number,
    seed,
)


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train an ART model on a dataset", description=run.__doc__)
    p.add_argument("--data", required=True, help="dataset directory (tradespace dataset generate)")
    p.add_argument(
        "--preset", choices=["cpu", "paper"], default="cpu", help="model and optimizer preset"
    )
    p.add_argument("--out", required=True, help="checkpoint directory")
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    p.add_argument(
        "--max-steps",
        type=integer("--max-steps", MAX_OPTIMIZER_STEPS),
        default=None,
        help=f"optimizer steps, 1 to {MAX_OPTIMIZER_STEPS:,} (default: the preset's)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument(
        "--lr-decay-from",
        type=integer("--lr-decay-from", MAX_OPTIMIZER_STEPS, low=0),
        default=None,
        metavar="STEP",
        help="decay the learning rate linearly from STEP to a tenth of it at --max-steps "
        f"(0 to {MAX_OPTIMIZER_STEPS:,}; default: constant after warm-up)",
    )
    p.add_argument(
        "--seed", type=seed("--seed"), default=0, help="training seed, 0 to 2^63 - 1 (default 0)"
    )
    p.add_argument(
        "--init",
        metavar="DIR",
        default=None,
        help="fine-tune this checkpoint (its network, weights and normalization) instead of starting "
        "from random weights; give it again with --resume",
    )
    p.add_argument(
        "--lr",
        type=number(float, "--lr", 0.0, 1.0),
        default=None,
        help="peak learning rate, above 0 and at most 1 (default: the preset's)",
    )
    p.add_argument(
        "--select-every",
        type=integer("--select-every", MAX_OPTIMIZER_STEPS),
        default=None,
        metavar="STEPS",
        help=f"closed-loop model selection (STEPS 1 to {MAX_OPTIMIZER_STEPS:,}): every STEPS steps "
        "score the network on fixed validation "
        "problems (ART-SCP failures + ART's Δv error against the refined cost) and keep the best "
        "(default: keep the last network)",
    )
    p.add_argument(
        "--zem",
        action="store_true",
        help="add the zero-effort miss T_k x_k - x_f (where the servicer would arrive with no more "
        "burns, relative to the waypoint) to the model's observation",
    )
    p.add_argument(
        "--select-count",
        type=integer("--select-count", MAX_SELECT_COUNT),
        default=32,
        metavar="K",
        help=f"validation problems of the closed-loop selection, 1 to {MAX_SELECT_COUNT:,} "
        "(default 32)",
    )
    add_fidelity_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(
        func=run, resume_hint="rerun with --resume to continue from the last checkpoint in {out}"
    )


def run(args: argparse.Namespace) -> int:
    """Train an ART model on a dataset directory (seeded; --resume continues after a kill)."""
    from tradespace.model.train import train

    selector = None
    if args.select_every is not None:
        from tradespace.evaluation.selection import Selector

        selector = Selector(
            args.select_count, args.fidelity, log=lambda line: print(line, file=sys.stderr)
        )
    res = train(
        args.data,
        args.out,
        preset_name=args.preset,
        device=args.device,
        max_steps=args.max_steps,
        resume=args.resume,
        seed=args.seed,
        progress=not args.quiet,
        decay_from=args.lr_decay_from,
        select_every=args.select_every,
        selector=selector,
        zem=args.zem,
        init=args.init,
        lr=args.lr,
    )
    print(
        f"{res.out}: {res.steps} steps, train loss {res.train_loss:.4f}, validation loss {res.val_loss:.4f}, "
        f"{res.n_params / 1e6:.2f} M parameters, {res.wall_s / 60:.1f} min; loss curves in {res.out / 'loss.png'}"
    )
    if res.selection is not None:
        b = res.selection
        print(
            f"selected: step {b['step']}, score {b['score']:.3f} (ART-SCP success {b['art_scp_success']:.0%}, "
            f"ART Δv error {b['dv_error']:.1%}, CVX's {b['dv_error_cvx']:.1%}, ART c₁ {b['art_c1']:.2f})"
        )
    return 0
