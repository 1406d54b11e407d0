"""Verify the linear J2 STM chain (``discretize``) against nonlinear two-body + J2 integration.

Run:  python benchmarks/verify_nonlinear.py [--cases leo e0.2-rep ...] [--passes 2] [--window keplerian]
                                            [--samples 400] [--json errors.json]

For every case of ``tradespace.verification.CASES`` it integrates chief and deputy once (DOP853,
rtol 1e-12), extracts mean chief elements and mean ROE by one-orbit averaging, seeds the STM chain
with them at t = 0 and prints (all in metres, a·ROE components [δa, δλ, δe_x, δe_y, δi_x, δi_y]):

1. the J2 STM error in mean a·ROE at t_end and its maximum over the span;
2. its split into the linearization error (STM vs exact secular propagation of both mean element
   sets) and the mean-theory + extraction error (exact secular vs integration), with the predicted
   Keplerian second-order term of a·δλ;
3. RTN position errors against the osculating truth: psi map of the STM state, exact map of the STM
   state, and exact map of the exact-secular state (= the osculating–mean offset alone);
4. the Keplerian (j2=False) chain on the same cases.
See docs/verification.md for the measured numbers and their reading.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

from tradespace.flight import WINDOWS
from tradespace.verification import CASES, kepler_second_order_dlambda, run_case

COMP = ("da", "dl", "dex", "dey", "dix", "diy")


def _row(name, vals, width=10):
    return f"{name:<12s}" + "".join(f"{v:>{width}.3g}" for v in vals)


def _header(extra=()):
    cols = list(COMP) + list(extra)
    return f"{'case':<12s}" + "".join(f"{c:>10s}" for c in cols)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--cases",
        nargs="*",
        default=list(CASES),
        choices=list(CASES),
        metavar="CASE",
        help=f"cases to run (default: all of {', '.join(CASES)})",
    )
    ap.add_argument(
        "--passes",
        type=int,
        default=None,
        help="nested one-period averages (default: the case's, 2)",
    )
    ap.add_argument(
        "--window", choices=WINDOWS, default=None, help="averaging window (default: keplerian)"
    )
    ap.add_argument("--samples", type=int, default=None, help="samples per orbit (default: 400)")
    ap.add_argument("--json", default=None, help="also write all errors to this JSON file")
    args = ap.parse_args()

    results = {}
    t_start = time.perf_counter()
    for name in args.cases:
        case = CASES[name]
        changes = {
            k: v
            for k, v in (
                ("passes", args.passes),
                ("window", args.window),
                ("samples_per_orbit", args.samples),
            )
            if v is not None
        }
        t0 = time.perf_counter()
        results[name] = (run_case(dataclasses.replace(case, **changes)), time.perf_counter() - t0)
    total = time.perf_counter() - t_start

    first = next(iter(results.values()))[0].case
    print(
        f"Linear J2 STM chain vs nonlinear two-body + J2 (DOP853, rtol {first.rtol:g}); mean by "
        f"{first.passes} nested one-period average(s), window {first.window}, {first.samples_per_orbit} "
        f"samples/orbit. All errors in m.\n"
    )
    print("Cases (kind, dt s, steps, span h, chief a km / e, max |a·δα| m over the span):")
    for name, (r, _) in results.items():
        c = r.case
        print(
            f"  {name:<12s} {c.kind:4s} dt={c.dt:6.1f} steps={c.n_steps:3d} span={r.t[-1] / 3600:5.2f} "
            f"a={float(c.chief.a) / 1e3:7.1f} e={float(c.chief.e):.3g}  sep={r.separation:10.1f}"
        )

    print("\n1. J2 STM error in mean a·ROE at t_end |x_stm - x_true| (m)")
    print(_header())
    for name, (r, _) in results.items():
        print(_row(name, r.err_stm_end))
    print("   ... and its maximum over the span")
    print(_header())
    for name, (r, _) in results.items():
        print(_row(name, r.err_stm))

    print(
        "\n2. Split (max over the span, m): linearization |x_stm - x_secular|, predicted a·δλ term at t_end"
    )
    print(_header(("dl pred",)))
    for name, (r, _) in results.items():
        print(_row(name, list(r.err_linearization) + [kepler_second_order_dlambda(r)]))
    print("   mean J2 theory + mean extraction |x_secular - x_true|, and its ratio to max |a·δα|")
    print(_header(("ratio",)))
    for name, (r, _) in results.items():
        print(_row(name, list(r.err_secular) + [r.err_secular.max() / r.separation]))

    print("\n3. RTN position error vs osculating truth, max over the span (m)")
    print(f"{'case':<12s}{'psi@STM':>10s}{'exact@STM':>10s}{'offset':>10s}{'offset/sep':>11s}")
    for name, (r, _) in results.items():
        print(
            f"{name:<12s}{r.err_pos_psi:>10.3g}{r.err_pos_exact:>10.3g}{r.err_pos_offset:>10.3g}"
            f"{r.err_pos_offset / r.separation:>11.2g}"
        )

    print(
        "\n4. Keplerian (j2=False) chain: max error over the span (m), and its psi-mapped position error"
    )
    print(_header(("pos psi",)))
    for name, (r, _) in results.items():
        print(_row(name, list(r.err_kep) + [r.err_pos_kep]))

    print(
        f"\nTotal {total:.2f} s; per case: "
        + ", ".join(f"{n} {dt:.2f} s ({r.n_rhs} rhs)" for n, (r, dt) in results.items())
    )
    if args.json:
        out = {
            name: {
                "separation_m": r.separation,
                "err_stm_end_m": r.err_stm_end.tolist(),
                "err_stm_max_m": r.err_stm.tolist(),
                "err_linearization_m": r.err_linearization.tolist(),
                "dlambda_second_order_pred_m": kepler_second_order_dlambda(r),
                "err_secular_m": r.err_secular.tolist(),
                "err_pos_psi_m": r.err_pos_psi,
                "err_pos_exact_m": r.err_pos_exact,
                "err_pos_offset_m": r.err_pos_offset,
                "err_kep_max_m": r.err_kep.tolist(),
                "err_pos_kep_m": r.err_pos_kep,
                "window_s": r.window,
                "passes": r.case.passes,
                "seconds": dt,
            }
            for name, (r, dt) in results.items()
        }
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
