"""The ``tradespace`` command line.

Every user mistake (a malformed number, e ≥ 1, an unknown option) ends in one line on stderr and
exit code 2; a traceback means a bug in tradespace, never in the input.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Callable, Sequence

import numpy as np

from tradespace import __version__

EXIT_USAGE = 2


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


# ----- argument parsing helpers ------------------------------------------------------------------

def parse_floats(text: str, count: int, what: str) -> np.ndarray:
    """Parse ``count`` comma-separated finite numbers, or raise CliError naming ``what``."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != count:
        raise CliError(f"{what}: expected {count} comma-separated numbers, got {len(parts)} in {text!r}")
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise CliError(f"{what}: not a list of numbers: {text!r}") from None
    if not np.all(np.isfinite(values)):
        raise CliError(f"{what}: numbers must be finite, got {text!r}")
    return values


def parse_elements(text: str):
    """Orbital elements from 'a_km,e,i_deg,raan_deg,argp_deg,M_deg'."""
    from tradespace.orbits import OrbitalElements

    v = parse_floats(text, 6, "orbital elements (a_km,e,i_deg,raan_deg,argp_deg,M_deg)")
    try:
        return OrbitalElements.from_degrees(*v)
    except ValueError as exc:
        raise CliError(str(exc)) from None


def positive(kind: Callable[[str], float | int], what: str) -> Callable[[str], float | int]:
    """An argparse type: a finite positive number of the given kind."""

    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        if not np.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{what} must be > 0, got {text!r}")
        return value

    return convert


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (no usage dump), exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


# ----- commands ----------------------------------------------------------------------------------

LEO_CHIEF_TEXT = "6738.14,5.58e-4,51.641,301.037,26.18,68.23"


def cmd_drift(args: argparse.Namespace) -> int:
    """Free drift of a deputy about a chief with the J2 STM (a demo of the dynamics layer)."""
    from tradespace import roe
    from tradespace.dynamics import discretize

    chief = parse_elements(args.chief)
    if args.initial_roe is not None:
        x0 = parse_floats(args.initial_roe, 6, "--initial-roe (a·ROE, m)")
    else:
        rtn = parse_floats(args.initial_rtn, 6, "--initial-rtn (R,T,N m; vR,vT,vN m/s)")
        try:
            x0 = chief.a * roe.from_rtn(chief, rtn, args.kind)
        except ValueError as exc:
            raise CliError(f"--initial-rtn: {exc}") from None
    try:
        lin = discretize(chief, dt=args.dt, n_steps=args.steps, kind=args.kind, j2=not args.no_j2)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    x = np.empty((lin.n_steps, 6))
    x[0] = x0
    for k in range(lin.n_steps - 1):
        x[k + 1] = lin.stm[k] @ x[k]
    rtn_traj = np.einsum("kij,kj->ki", lin.psi, x)
    if args.json:
        json.dump({"kind": args.kind, "dt_s": lin.dt, "t_s": lin.t.tolist(), "roe_m": x.tolist(),
                   "rtn": rtn_traj.tolist()}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"free drift, {args.kind} ROE, {'J2' if not args.no_j2 else 'Keplerian'} STM, "
          f"dt = {lin.dt:g} s, {lin.n_steps} steps")
    print(f"{'t [min]':>9} {'R [km]':>10} {'T [km]':>10} {'N [km]':>10}   a·ROE [m]")
    stride = max(1, lin.n_steps // 12)
    for k in list(range(0, lin.n_steps, stride)) + ([lin.n_steps - 1] if (lin.n_steps - 1) % stride else []):
        r = rtn_traj[k, :3] / 1e3
        print(f"{lin.t[k] / 60:9.1f} {r[0]:10.3f} {r[1]:10.3f} {r[2]:10.3f}   "
              + " ".join(f"{v:9.1f}" for v in x[k]))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="tradespace", description=(
        "Rendezvous tradespace exploration: passively safe trajectories, Δv against flight time. "
        "Units: inputs state their units in each option's help; SI inside."))
    parser.add_argument("--version", action="version", version=f"tradespace {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("drift", help="free drift with the J2 relative dynamics (dynamics demo)",
                       description=cmd_drift.__doc__)
    p.add_argument("--chief", default=LEO_CHIEF_TEXT, metavar="A_KM,E,I_DEG,RAAN_DEG,ARGP_DEG,M_DEG",
                   help="chief mean elements: a in km, angles in degrees (default: the paper's LEO chief)")
    p.add_argument("--kind", choices=["qns", "eroe"], default="qns", help="ROE set (default qns)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--initial-rtn", default="-4000,-17500,0,0,6.849,0", metavar="R,T,N,VR,VT,VN",
                   help="initial relative state in the chief RTN frame: m and m/s "
                        "(default: the LEO scenario's nominal start)")
    g.add_argument("--initial-roe", metavar="X1,...,X6", help="initial a·ROE in m (instead of --initial-rtn)")
    p.add_argument("--dt", type=positive(float, "--dt"), default=171.4, help="time step, s (default 171.4)")
    p.add_argument("--steps", type=positive(int, "--steps"), default=50, help="number of epochs (default 50)")
    p.add_argument("--no-j2", action="store_true", help="Keplerian STM instead of J2")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_drift)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"tradespace: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("tradespace: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
