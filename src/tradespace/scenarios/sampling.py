"""Seeded sampling: instance ``index`` of a scenario as a function of ``(seed, index)`` alone.

Choices where the paper is open (docs/optimization.md):

* "c ± linspace(lo, hi, n)" is read as the centre c plus one grid offset drawn uniformly.
* Boundary states given in RTN are mapped to ROE with the *linear* map Ψ of the discretized model
  at that epoch (x = Ψ⁻¹ x_RTN), so the optimizer's model reproduces the RTN values exactly.
  The elliptic initial state is given as element differences and uses the exact eROE definition.

Chief draws (``chiefs``, elliptic only): ``"grid"`` is the paper's table, each element one of 10
values; ``"continuous"`` (a training-data option, not the paper's) draws the chief over the same
ranges without the grid, with e half uniform and half log-uniform, so that the near-circular orbits
between the grid's e = 0.001 and 0.04 (where most catalog objects lie) are represented
(:func:`continuous_chief`). The boundary conditions are the same draws in both.
"""

from __future__ import annotations

import numpy as np

from tradespace.dynamics import LinearDynamics, discretize
from tradespace.errors import InputError
from tradespace.orbits import OrbitalElements
from tradespace.scenarios.problem import Problem
from tradespace.scenarios.start import offset_start
from tradespace.scenarios.tables import (
    ELLIPTIC,
    ELLIPTIC_CHIEF_GRID,
    ELLIPTIC_INITIAL_GRID,
    ELLIPTIC_TERMINAL_RTN,
    LEO,
    LEO_CHIEF,
    LEO_INITIAL_RTN,
    LEO_TERMINAL_RTN,
    spec,
)

CHIEF_DRAWS: tuple[str, ...] = ("grid", "continuous")
_SALT = {"leo": 1, "elliptic": 2}
_CONTINUOUS_CHIEF_STREAM = 1  # appended to the instance's seed sequence: the chief's own stream


def _rtn_to_state(lin: LinearDynamics, k: int, rtn: np.ndarray) -> np.ndarray:
    """a·ROE (m) whose linear RTN image at epoch k is ``rtn`` (m, m/s)."""
    return np.linalg.solve(lin.psi[k], rtn)


def _draw_start(
    scenario: str, seed: int, index: int, n_steps: int | None
) -> tuple[np.random.Generator, int]:
    """The instance's generator, after its first draw (the horizon N, or ``n_steps`` if given)."""
    table = spec(scenario)
    if int(seed) != seed or seed < 0 or int(index) != index or index < 0:
        raise InputError(
            f"seed and index must be non-negative integers, got seed={seed!r}, index={index!r}"
        )
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(index), _SALT[scenario]]))
    n = int(rng.choice(table.horizons))
    if n_steps is not None:
        if int(n_steps) != n_steps or n_steps < 2:
            raise InputError(f"n_steps must be an integer >= 2, got {n_steps!r}")
        n = int(n_steps)
    return rng, n


def continuous_chief(seed: int, index: int) -> OrbitalElements:
    """A chief drawn over the elliptic table's ranges, not its grid (mean elements, SI): a uniform
    in [6500, 11000] km; e with probability ½ uniform, else log-uniform, in [0.001, 0.35]; i
    uniform in [0.001, π − 0.001] rad; Ω, ω, M uniform in [0, 2π). Its own random stream of
    (seed, index), so instance (seed, index) keeps the grid draw's horizon and boundary conditions.
    """
    _draw_start("elliptic", seed, index, None)  # validates (seed, index)
    rng = np.random.default_rng(
        np.random.SeedSequence([int(seed), int(index), _SALT["elliptic"], _CONTINUOUS_CHIEF_STREAM])
    )
    g = ELLIPTIC_CHIEF_GRID
    a = rng.uniform(g.a[0], g.a[-1])
    e_lo, e_hi = g.e[0], g.e[-1]
    e_uniform, e_log = rng.uniform(e_lo, e_hi), np.exp(rng.uniform(np.log(e_lo), np.log(e_hi)))
    e = e_uniform if rng.random() < 0.5 else e_log
    i = rng.uniform(g.i[0], g.i[-1])
    raan, argp, mean_anomaly = rng.uniform(0.0, 2 * np.pi, 3)
    return OrbitalElements(
        float(a), float(e), float(i), float(raan), float(argp), float(mean_anomaly)
    )


def check_chiefs(scenario: str, chiefs: str) -> None:
    """InputError unless ``chiefs`` is a known chief draw that ``scenario`` has (LEO: "grid" only)."""
    if chiefs not in CHIEF_DRAWS:
        raise InputError(f"unknown chief draw {chiefs!r}; expected one of {', '.join(CHIEF_DRAWS)}")
    if chiefs != "grid" and scenario != "elliptic":
        raise InputError(
            f"the {scenario!r} scenario has one fixed chief; chiefs={chiefs!r} is for elliptic"
        )


def sample(
    scenario: str, seed: int = 0, index: int = 0, n_steps: int | None = None, chiefs: str = "grid"
) -> Problem:
    """Instance ``index`` of ``scenario`` ("leo" or "elliptic"), a function of (seed, index) only.

    ``n_steps`` overrides the randomized horizon (it must be one of the scenario's choices or any
    N ≥ 2 the user wants; the rest of the draw is unchanged). ``chiefs`` (elliptic only): "grid",
    the paper's table, or "continuous", :func:`continuous_chief` (the module docstring).
    """
    check_chiefs(scenario, chiefs)
    if scenario == "elliptic":
        chief = continuous_chief(seed, index) if chiefs == "continuous" else None
        return elliptic_problem(seed, index, chief=chief, n_steps=n_steps)
    rng, n = _draw_start(scenario, seed, index, n_steps)
    chief = LEO_CHIEF
    lin = discretize(chief, LEO.dt, n, LEO.kind)
    g = LEO_INITIAL_RTN
    rtn0 = np.array(
        [
            g.r[0] + rng.choice(g.r[1]),
            g.t[0] + rng.choice(g.t[1]),
            0.0,
            0.0,
            g.vt[0] + rng.choice(g.vt[1]),
            0.0,
        ]
    )
    x0 = _rtn_to_state(lin, 0, rtn0)
    xf = _rtn_to_state(lin, n - 1, LEO_TERMINAL_RTN[rng.integers(len(LEO_TERMINAL_RTN))])
    return Problem(
        scenario=scenario,
        seed=int(seed),
        index=int(index),
        chief=chief,
        kind=LEO.kind,
        dt=LEO.dt,
        n_steps=n,
        x0=x0,
        xf=xf,
        u_max=LEO.u_max,
        safety=LEO.safety,
    )


def elliptic_problem(
    seed: int, index: int, chief: OrbitalElements | None = None, n_steps: int | None = None
) -> Problem:
    """Elliptic-scenario instance (seed, index) about ``chief`` (mean elements, SI; default: the
    grid chief that :func:`sample` draws).

    The horizon and the boundary conditions (initial element offsets, ``ELLIPTIC_INITIAL_GRID.dM``, terminal
    waypoint ``ELLIPTIC_TERMINAL_RTN``) are drawn exactly as in ``sample("elliptic", seed, index)``;
    the grid chief is always drawn (keeping the stream aligned) and then replaced by ``chief``, so
    ``elliptic_problem(s, i, sample("elliptic", s, i).chief) == sample("elliptic", s, i)``.
    Used by the debris experiment (a catalog object as the chief).
    """
    rng, n = _draw_start("elliptic", seed, index, n_steps)
    cg = ELLIPTIC_CHIEF_GRID
    grid_chief = OrbitalElements(
        *(rng.choice(v) for v in (cg.a, cg.e, cg.i, cg.raan, cg.argp, cg.M))
    )
    chief = grid_chief if chief is None else chief
    lin = discretize(chief, ELLIPTIC.dt, n, ELLIPTIC.kind)
    ig = ELLIPTIC_INITIAL_GRID
    offsets = np.array(
        [
            rng.choice(ig.da),
            rng.choice(ig.de),
            rng.choice(ig.di),
            rng.choice(ig.draan),
            rng.choice(ig.dargp),
            ig.dM,
        ]
    )
    x0 = offset_start(chief, offsets)
    xf = _rtn_to_state(lin, n - 1, ELLIPTIC_TERMINAL_RTN)
    return Problem(
        scenario="elliptic",
        seed=int(seed),
        index=int(index),
        chief=chief,
        kind=ELLIPTIC.kind,
        dt=ELLIPTIC.dt,
        n_steps=n,
        x0=x0,
        xf=xf,
        u_max=ELLIPTIC.u_max,
        safety=ELLIPTIC.safety,
    )
