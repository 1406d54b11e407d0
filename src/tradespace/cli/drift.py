"""``tradespace drift``: free drift of a deputy about a chief (a demo of the dynamics layer)."""

from __future__ import annotations

import argparse

import numpy as np

from tradespace.cli.args import parse_elements, parse_floats, positive
from tradespace.cli.common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser(
        "drift",
        help="free drift with the J2 relative dynamics (dynamics demo)",
        description=run.__doc__,
    )
    p.add_argument(
        "--chief",
        default=None,
        metavar="A_KM,E,I_DEG,RAAN_DEG,ARGP_DEG,M_DEG",
        help="chief mean elements: a in km, angles in degrees (default: the paper's LEO chief)",
    )
    p.add_argument("--kind", choices=["qns", "eroe"], default="qns", help="ROE set (default qns)")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--initial-rtn",
        default=None,
        metavar="R,T,N,VR,VT,VN",
        help="initial relative state in the chief RTN frame: m and m/s "
        "(default: the LEO scenario's nominal start)",
    )
    g.add_argument(
        "--initial-roe", metavar="X1,...,X6", help="initial a·ROE in m (instead of --initial-rtn)"
    )
    p.add_argument(
        "--dt", type=positive(float, "--dt"), default=171.4, help="time step, s (default 171.4)"
    )
    p.add_argument(
        "--steps", type=positive(int, "--steps"), default=50, help="number of epochs (default 50)"
    )
    p.add_argument("--no-j2", action="store_true", help="Keplerian STM instead of J2")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Free drift of a deputy about a chief with the J2 STM (a demo of the dynamics layer)."""
    from tradespace import roe, scenarios
    from tradespace.dynamics import discretize

    chief = scenarios.LEO_CHIEF if args.chief is None else parse_elements(args.chief, "--chief")
    if args.initial_roe is not None:
        x0 = parse_floats(args.initial_roe, 6, "--initial-roe (a·ROE, m)")
    else:
        rtn = (
            scenarios.LEO_INITIAL_RTN.nominal_rtn
            if args.initial_rtn is None
            else parse_floats(args.initial_rtn, 6, "--initial-rtn (R,T,N m; vR,vT,vN m/s)")
        )
        x0 = chief.a * roe.from_rtn(chief, rtn, args.kind)
    lin = discretize(chief, dt=args.dt, n_steps=args.steps, kind=args.kind, j2=not args.no_j2)
    x = lin.propagate(x0)
    rtn_traj = np.einsum("kij,kj->ki", lin.psi, x)
    if args.json:
        return print_json(
            {
                "kind": args.kind,
                "dt_s": lin.dt,
                "t_s": lin.t.tolist(),
                "roe_m": x.tolist(),
                "rtn": rtn_traj.tolist(),
            }
        )
    print(
        f"free drift, {args.kind} ROE, {'J2' if not args.no_j2 else 'Keplerian'} STM, "
        f"dt = {lin.dt:g} s, {lin.n_steps} steps"
    )
    print(f"{'t [min]':>9} {'R [km]':>10} {'T [km]':>10} {'N [km]':>10}   a·ROE [m]")
    stride = max(1, lin.n_steps // 12)
    for k in list(range(0, lin.n_steps, stride)) + (
        [lin.n_steps - 1] if (lin.n_steps - 1) % stride else []
    ):
        r = rtn_traj[k, :3] / 1e3
        print(
            f"{lin.t[k] / 60:9.1f} {r[0]:10.3f} {r[1]:10.3f} {r[2]:10.3f}   "
            + " ".join(f"{v:9.1f}" for v in x[k])
        )
    return 0
