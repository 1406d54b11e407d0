"""The compiled flights (`flight_loops.fly_bodies`, each body alone) against scipy's DOP853: accuracy and speed.

Run:  python benchmarks/bench_flights.py [--bodies 547] [--samples 1857] [--seed 0]

Three measurements, the source of the figures in docs/mission.md:

1. **Against `solve_ivp` flown alone** (DOP853, the flights' rtol 1e-11 and atol 1e-5 m / 1e-8 m/s),
   on random orbits (a 7000–10000 km, e < 0.3) over 6 h: the largest position difference.
2. **Against a tight reference** (the same method at rtol 1e-14): for chiefs at e 0.001, 0.1 and
   0.3 with deputies 0.1, 1 and 20 km away, the absolute and the chief-relative position errors of
   the compiled per-body flight and of scipy's shared-step system (`flight.integrate_bodies`).
3. **Time** of one trade study's drift flight (default: 547 bodies over 6 h at 1857 samples, as
   the representative study's 12 refinements): compiled against the shared-step scipy system,
   median of 3 each, one core.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from tradespace import flight_loops, jit
from tradespace.flight.integrate import _ATOL, _ATOL_6, _RTOL, _dop853, integrate_bodies
from tradespace.orbits import OrbitalElements, elements_to_rv

HOURS_6 = 21600.0


def random_states(rng: np.random.Generator, m: int) -> np.ndarray:
    """``m`` ECI states ``(m, 6)`` on random orbits (a 7000–10000 km, e < 0.3)."""
    out = []
    for _ in range(m):
        oe = OrbitalElements(
            a=7.0e6 + 3.0e6 * rng.random(),
            e=0.3 * rng.random(),
            i=3.0 * rng.random(),
            raan=6.0 * rng.random(),
            argp=6.0 * rng.random(),
            M=6.0 * rng.random(),
        )
        out.append(np.concatenate(elements_to_rv(oe)))
    return np.array(out)


def compiled(
    y0: np.ndarray, t: np.ndarray, rtol: float = _RTOL, atol: np.ndarray = _ATOL_6
) -> np.ndarray:
    y, ok = flight_loops.fly_bodies(jit.contiguous(y0), t, True, rtol, atol, *_dop853())
    assert ok.all()
    return y


def shared_steps(y0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """scipy's one 6M-state system (every body the same steps), ``(T, M, 6)``."""
    sol = integrate_bodies(
        y0[:, :3],
        y0[:, 3:],
        t[-1],
        j2=True,
        rtol=_RTOL,
        atol_pos=_ATOL[0],
        atol_vel=_ATOL[1],
        t_eval=t,
    )
    return sol.y.T.reshape(len(t), len(y0), 6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=547)
    ap.add_argument("--samples", type=int, default=1857)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    jit.load()

    y0 = random_states(rng, 8)
    t = np.linspace(0.0, HOURS_6, 301)
    got = compiled(y0, t)
    worst = 0.0
    for b in range(len(y0)):
        ref = solve_ivp(
            lambda _t, y: flight_loops.gravity_rhs(y, True),
            (0.0, HOURS_6),
            y0[b],
            method="DOP853",
            rtol=_RTOL,
            atol=_ATOL_6,
            t_eval=t,
        )
        worst = max(worst, float(np.abs(ref.y.T[:, :3] - got[:, b, :3]).max()))
    print(
        f"1. against solve_ivp flown alone, {len(y0)} random orbits over 6 h: max |Δr| {worst:.1e} m"
    )

    print(
        "2. against the same method at rtol 1e-14 over 6 h (absolute | relative to the chief, max over 3 deputies):"
    )
    t = np.linspace(0.0, HOURS_6, args.samples)
    for e in (0.001, 0.1, 0.3):
        chief = OrbitalElements(
            a=8.0e6 if e < 0.2 else 1.0e7, e=e, i=0.9, raan=0.3, argp=0.5, M=0.2
        )
        r, v = elements_to_rv(chief)
        ys = [np.concatenate([r, v])]
        for sep in (100.0, 1000.0, 20000.0):
            d = rng.normal(size=3)
            d *= sep / np.linalg.norm(d)
            ys.append(np.concatenate([r + d, v + 1e-3 * d]))
        y0 = np.array(ys)
        ref = compiled(y0, t, 1e-14, _ATOL_6 * 1e-4)
        rel_ref = ref[:, 1:, :3] - ref[:, :1, :3]
        for name, y in (
            ("compiled, per body", compiled(y0, t)),
            ("scipy, shared steps", shared_steps(y0, t)),
        ):
            ab = np.abs(y[..., :3] - ref[..., :3]).max()
            rel = np.abs(y[:, 1:, :3] - y[:, :1, :3] - rel_ref).max()
            print(f"   e = {e:<5}  {name:<20} {ab * 1e3:6.2f} mm | {rel * 1e3:6.2f} mm")

    y0 = random_states(rng, args.bodies)
    times = {}
    for name, fn in (("compiled, per body", compiled), ("scipy, shared steps", shared_steps)):
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            fn(y0, t)
            runs.append(time.perf_counter() - t0)
        times[name] = float(np.median(runs))
    print(
        f"3. {args.bodies} bodies over 6 h at {args.samples} samples, median of 3: "
        + ", ".join(f"{k} {v:.3f} s" for k, v in times.items())
        + f" ({times['scipy, shared steps'] / times['compiled, per body']:.1f}x)"
    )


if __name__ == "__main__":
    main()
