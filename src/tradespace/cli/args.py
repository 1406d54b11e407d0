"""What the commands share in parsing: argparse types, the one-line-error parser, the option groups
several commands take (one definition each), and the reading of those options into the package's
objects. Imports nothing heavy at the top: ``tradespace --help`` builds every parser."""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from tradespace.errors import TradespaceError
from tradespace.fidelity import DEFAULT_FIDELITY, PAPER_FIDELITY

EXIT_USAGE = 2


class CliError(TradespaceError):
    """A combination of options that makes no sense (one line, exit code 2)."""


class Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (no usage dump), exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


# ----- argparse types and text → numbers ---------------------------------------------------------


def parse_floats(text: str, count: int, what: str) -> np.ndarray:
    """Parse ``count`` comma-separated finite numbers, or raise CliError naming ``what``."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != count:
        raise CliError(
            f"{what}: expected {count} comma-separated numbers, got {len(parts)} in {text!r}"
        )
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise CliError(f"{what}: not a list of numbers: {text!r}") from None
    if not np.all(np.isfinite(values)):
        raise CliError(f"{what}: numbers must be finite, got {text!r}")
    return values


def parse_elements(text: str, what: str):
    """Orbital elements from 'a_km,e,i_deg,raan_deg,argp_deg,M_deg' for option ``what``: InputError
    if not an orbit, or not one the models can fly (perigee, apogee, equatorial; refused even with
    --force, which is for extrapolation, not for impossible orbits)."""
    from tradespace.orbits import OrbitalElements, check_physical

    values = parse_floats(text, 6, f"{what} (a_km,e,i_deg,raan_deg,argp_deg,M_deg)")
    return check_physical(OrbitalElements.from_degrees(*values), what)


# Bounds: every size or count an option takes has one, stated in its help and refused at parse time
# in one line (a typo such as --count 1000000000 must not start an unbounded plan). Far above what
# any real run asks for.
MAX_INSTANCES = 10_000_000  # dataset generate --count, evaluate --count/--monte-carlo/--nonlinear
MAX_SHARDS = 100_000  # dataset generate: --count / --shard-size (tradespace.dataset.generate)
MAX_TARGETS = 10_000_000  # sweep --limit, --show
MAX_FLIGHT_TIMES = 1000  # pareto and sweep --count
MAX_TOF_H = 240.0  # --tof-min, --tof-max: ten days (the models' context is far shorter)
MAX_WORKERS = 1024  # --workers
MAX_OPTIMIZER_STEPS = 100_000_000  # train --max-steps, --select-every, --lr-decay-from
MAX_SELECT_COUNT = 10_000  # train --select-count
MAX_SEED = 2**63 - 1  # --seed, --index: a 64-bit signed integer (HDF5 attributes, torch)


def _show(v: float) -> str:
    if v == MAX_SEED:
        return "2^63 - 1"
    if float(v).is_integer() and abs(v) < 1e15:
        return f"{int(v):,}"
    return f"{v:g}"


def number(
    kind: Callable[[str], float | int],
    what: str,
    low: float = 0.0,
    high: float = np.inf,
    low_inclusive: bool = False,
) -> Callable[[str], float | int]:
    """An argparse type: a finite number of ``kind`` above ``low`` (or at it) and at most ``high``."""

    def convert(text: str):
        try:
            value = kind(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(
                f"{what} must be {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if (
            not (kind is int or np.isfinite(value))
            or value > high
            or value < low
            or (value == low and not low_inclusive)
        ):
            show = _show if kind is int else (lambda v: f"{v:g}")
            first, inclusive = low, low_inclusive
            if kind is int:  # an integer's bounds as the first and last allowed values
                first, inclusive = int(np.floor(low)) + (0 if low_inclusive else 1), True
            rule = (
                f"between {show(first)} and {show(high)}"
                if np.isfinite(high)
                else f">= {show(first)}"
                if inclusive
                else f"a finite number > {show(first)}"
            )
            raise argparse.ArgumentTypeError(f"{what} must be {rule}, got {text!r}")
        return value

    return convert


def integer(what: str, high: float, low: int = 1) -> Callable[[str], int]:
    """An argparse type: an integer from ``low`` to ``high``."""
    return number(int, what, low, high, low_inclusive=True)


def seed(what: str) -> Callable[[str], int]:
    """An argparse type: a seed or index, 0 to 2^63 - 1."""
    return integer(what, MAX_SEED, low=0)


def positive(kind: Callable[[str], float | int], what: str) -> Callable[[str], float | int]:
    """An argparse type: a finite positive number of the given kind."""
    return number(kind, what)


def non_negative_int(what: str) -> Callable[[str], int]:
    """An argparse type: an integer ≥ 0."""
    return number(int, what, low_inclusive=True)


def hours(what: str, high: float = np.inf) -> Callable[[str], float]:
    """An argparse type: a positive, finite number of hours (at most ``high``), returned in seconds."""
    convert = number(float, what, high=high)
    return lambda text: convert(text) * 3600.0


# ----- option groups of several commands ---------------------------------------------------------


def add_fidelity_option(
    p: argparse.ArgumentParser, default: str | None = DEFAULT_FIDELITY, note: str = "default"
) -> None:
    """--fidelity linear|mean-j2 (solve, train, pareto, sweep, evaluate)."""
    p.add_argument(
        "--fidelity",
        choices=[DEFAULT_FIDELITY, PAPER_FIDELITY],
        default=default,
        help="the model SCvx* refines on and c₁ is counted on: mean-j2, the exact secular-J2 relative "
        f"motion ({note}), or linear, the paper's LTV model (datasets, ablations)",
    )


def add_workers_options(p: argparse.ArgumentParser) -> None:
    """--workers N | --scheduler tcp://HOST:PORT (dataset generate and aggregate, sweep, evaluate)."""
    ex = p.add_mutually_exclusive_group()
    ex.add_argument(
        "--workers",
        type=integer("--workers", MAX_WORKERS),
        default=None,
        help=f"local worker processes, 1 to {MAX_WORKERS:,} (default: all cores)",
    )
    ex.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask distributed cluster instead"
    )


def add_boundary_options(p: argparse.ArgumentParser) -> None:
    """--initial-elements | --initial-roe | --initial-rtn and --final-rtn (pareto and sweep), read by
    :func:`start_from_args` and :func:`final_from_args`."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--initial-elements",
        metavar="DA,DE,DI,DRAAN,DARGP,DM",
        help="servicer's initial mean elements minus the target's: δa in m, δe, then δi, δΩ, δω, δM in "
        "degrees (default: the paper's representative start, whose offsets are δa −15697 m, δe "
        "2.455e-4, δi 0.0191°, δΩ −0.0019°, δω −0.0610°, δM −1.716°: on its own target exactly "
        "the a·eROE below, on any other target the same kind of approach)",
    )
    g.add_argument(
        "--initial-roe",
        metavar="X1,...,X6",
        help="servicer's initial a·eROE, m: a·(δa, δλ, δex, δey, δix, δiy), the same numbers about any "
        "target (the paper's representative: −15.1, −300, 53.1, −19.6, 3.05, −0.18 km)",
    )
    g.add_argument(
        "--initial-rtn",
        metavar="R,T,N,VR,VT,VN",
        help="servicer's initial state in the target's RTN frame: m and m/s (instead of --initial-roe)",
    )
    p.add_argument(
        "--final-rtn",
        default="0,1500,0,0,0,0",
        metavar="R,T,N,VR,VT,VN",
        help="terminal waypoint in the target's RTN frame: m and m/s (default 1.5 km along-track, at rest)",
    )


def add_flight_time_options(
    p: argparse.ArgumentParser, shortest: str, longest: str, count: str
) -> None:
    """--tof-min H, --tof-max H (read by :func:`flight_times`) and --count B (pareto and sweep), with
    the command's help texts (the bounds are added to them)."""
    bound = f"; above 0, at most {MAX_TOF_H:g} h"
    for option, text in (("--tof-min", shortest), ("--tof-max", longest)):
        p.add_argument(
            option, type=hours(option, MAX_TOF_H), default=None, metavar="H", help=text + bound
        )
    p.add_argument(
        "--count",
        type=integer("--count", MAX_FLIGHT_TIMES),
        default=6,
        metavar="B",
        help=f"{count}; 1 to {MAX_FLIGHT_TIMES:,}",
    )


# ----- those options read -------------------------------------------------------------------------


def start_from_args(args: argparse.Namespace, chief):
    """The servicer's :class:`tradespace.scenarios.Start` from --initial-elements/--initial-roe/
    --initial-rtn (about ``chief``; None: a sweep's many targets); none given: the representative
    scenario's (:meth:`tradespace.scenarios.TradeScenario.start`)."""
    from tradespace import scenarios
    from tradespace.dynamics import discretize

    if args.initial_elements is not None:
        v = parse_floats(
            args.initial_elements, 6, "--initial-elements (δa m; δe; δi, δΩ, δω, δM deg)"
        )
        return scenarios.Start("elements", (v[0], v[1], *np.radians(v[2:])))
    if args.initial_roe is not None:
        return scenarios.Start(
            "eroe", tuple(parse_floats(args.initial_roe, 6, "--initial-roe (a·eROE, m)"))
        )
    if args.initial_rtn is not None:
        rtn = parse_floats(args.initial_rtn, 6, "--initial-rtn (R,T,N m; vR,vT,vN m/s)")
        psi0 = discretize(chief, scenarios.ELLIPTIC.dt, 2, scenarios.ELLIPTIC.kind).psi[0]
        return scenarios.Start("eroe", tuple(np.linalg.solve(psi0, rtn)))
    return scenarios.REPRESENTATIVE.start(chief)


def final_from_args(args: argparse.Namespace) -> np.ndarray:
    """The terminal waypoint (RTN, m and m/s) from --final-rtn."""
    return parse_floats(args.final_rtn, 6, "--final-rtn (R,T,N m; vR,vT,vN m/s)")


def flight_times(args: argparse.Namespace) -> tuple[float, float]:
    """--tof-min and --tof-max in s, defaulting to the representative scenario's 4.16 .. 6.0 h."""
    from tradespace import scenarios

    lo, hi = scenarios.REPRESENTATIVE.tof_h
    return (lo * 3600 if args.tof_min is None else args.tof_min), (
        hi * 3600 if args.tof_max is None else args.tof_max
    )
