"""The paper's two rendezvous scenarios (LEO, elliptic) and their seeded domain randomization.

A :class:`Problem` is plain data: chief mean elements, ROE kind, time grid, boundary states (a·ROE,
m), control bound, the passive-safety geometry and the uncertainty model. It round-trips through
JSON. :func:`sample` draws instance ``index`` of a scenario from ``(seed, index)`` alone, so any
instance can be regenerated without the ones before it.

Values are the paper's Table "Domain randomization" and its appendix "Uncertainty models".
Choices where the paper is open (each documented in docs/optimization.md):

* "c ± linspace(lo, hi, n)" is read as the centre c plus one grid offset drawn uniformly.
* Boundary states given in RTN are mapped to ROE with the *linear* map Ψ of the discretized model
  at that epoch (x = Ψ⁻¹ x_RTN), so the optimizer's model reproduces the RTN values exactly.
  The elliptic initial state is given as element differences and uses the exact eROE definition.
* Flight time is t_f = (N−1)·Δt, from the first impulse to the last one, which lands on the
  waypoint. The paper's table fixes it: "when N = 50, t_f = 140 min" (LEO, 49 × 171.4 s) and
  "360 min" (elliptic, 49 × 440.8 s); its representative range 4.16 h ≤ t_f ≤ 6.0 h is then
  exactly the trained horizons N = 35..50.
* Drift epochs of the safety check are τ_i = linspace(0, τ^s, N_s) after each maneuver (the
  safety model checks 16 dense epochs per interval of them: the whole drift), the first
  being the post-maneuver state itself.
* LEO checks passive safety after every maneuver k = 1..N; the elliptic scenario relaxes the last
  one (k = N), whose post-maneuver state is the fixed terminal waypoint, as the paper does.

Chief draws (``chiefs``, elliptic only): ``"grid"`` is the paper's table, each element one of 10
values; ``"continuous"`` (a training-data option, not the paper's) draws the chief over the same
ranges without the grid, with e half uniform and half log-uniform, so that the near-circular orbits
between the grid's e = 0.001 and 0.04 (where most catalog objects lie) are represented
(:func:`continuous_chief`). The boundary conditions are the same draws in both.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from tradespace import roe
from tradespace.dynamics import LinearDynamics, discretize
from tradespace.errors import InputError
from tradespace.orbits import OrbitalElements

SCENARIOS: tuple[str, ...] = ("leo", "elliptic")
CHIEF_DRAWS: tuple[str, ...] = ("grid", "continuous")
_SALT = {"leo": 1, "elliptic": 2}
_CONTINUOUS_CHIEF_STREAM = 1  # appended to the instance's seed sequence: the chief's own stream


@dataclass(frozen=True)
class SafetyParams:
    """Passive safety after every maneuver: drift over τ^s, checked at N_s epochs.

    The active domain at maneuver epoch t_k is the approach ellipsoid (sphere, radius r_ae) while
    t_k < t_switch, the keep-out zone (sphere, radius r_koz) afterwards.
    """

    tau_s: float  # drift horizon, s
    n_s: int  # number of drift epochs
    r_ae: float  # approach-ellipsoid radius, m
    r_koz: float  # keep-out-zone radius, m
    t_switch: float  # switch time, s from the first epoch
    relax_final: bool  # no safety check after the final maneuver (elliptic scenario)

    def drift_times(self) -> np.ndarray:
        """τ_i, s, shape (N_s,): linspace(0, τ^s, N_s)."""
        return np.linspace(0.0, self.tau_s, self.n_s)


@dataclass(frozen=True)
class Uncertainty:
    """Navigation, execution (Gates) and process noise, and the risk level (paper, appendix).

    Navigation: per-component standard deviation ρ·s_j of the a·ROE state (m), ρ the range (m),
    s interpolated between s1 (ρ ≥ ρ1) and s2 (ρ ≤ ρ2). This is the dimensionally consistent
    reading of the paper's Σ_nav = ρ s sᵀ (which, read literally, is rank one with units m³): the
    covariance used is diag((ρ s)²) in m².
    """

    s1: tuple[float, ...] = (4e-5, 400e-5, 4e-5, 2e-5, 2e-5, 4e-5)
    s2: tuple[float, ...] = (1e-4, 40e-4, 20e-4, 20e-4, 20e-4, 20e-4)
    rho1: float = 1e4  # m
    rho2: float = 1e3  # m
    sigma_m1: float = 2e-3  # m/s, magnitude error (fixed part)
    sigma_m2: float = 3e-4  # magnitude error proportional to ‖u‖
    sigma_p1: float = 0.3e-3  # m/s, pointing error (fixed part)
    sigma_p2: float = 3e-4  # pointing error proportional to ‖u‖
    q_process: float = 1e-6  # m², process noise Q = q I₆ added per drift step
    delta: float = 0.003  # risk level Δ


@dataclass(frozen=True)
class Problem:
    """One rendezvous instance; x0 and xf are a·ROE in m, u_max in m/s, dt in s."""

    scenario: str
    seed: int
    index: int
    chief: OrbitalElements
    kind: str
    dt: float
    n_steps: int
    x0: np.ndarray
    xf: np.ndarray
    u_max: float
    safety: SafetyParams
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    j2: bool = True

    @property
    def tof(self) -> float:
        """Flight time (N−1)·Δt, s: first to last impulse (the paper's table: N = 50 ↔ 140 / 360 min)."""
        return (self.n_steps - 1) * self.dt

    def dynamics(self) -> LinearDynamics:
        """The discretized model this problem is posed on."""
        return discretize(self.chief, self.dt, self.n_steps, self.kind, self.j2)

    def with_steps(self, n_steps: int) -> Problem:
        """The same problem with another horizon; the RTN terminal waypoint is kept."""
        d = self.to_dict()
        d["n_steps"] = int(n_steps)
        new = Problem.from_dict(d)
        lin_old, lin_new = self.dynamics(), new.dynamics()
        rtn_f = lin_old.psi[-1] @ self.xf
        d["xf"] = np.linalg.solve(lin_new.psi[-1], rtn_f).tolist()
        return Problem.from_dict(d)

    # ----- plain-data round trip ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "index": self.index,
            "chief": dict(
                zip(("a", "e", "i", "raan", "argp", "M"), map(float, self.chief.as_array()))
            ),
            "kind": self.kind,
            "dt": self.dt,
            "n_steps": self.n_steps,
            "x0": np.asarray(self.x0).tolist(),
            "xf": np.asarray(self.xf).tolist(),
            "u_max": self.u_max,
            "safety": asdict(self.safety),
            "uncertainty": {
                k: list(v) if isinstance(v, tuple) else v
                for k, v in asdict(self.uncertainty).items()
            },
            "j2": self.j2,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Problem:
        unc = {
            k: tuple(v) if isinstance(v, list) else v for k, v in d.get("uncertainty", {}).items()
        }
        return cls(
            scenario=d["scenario"],
            seed=int(d["seed"]),
            index=int(d["index"]),
            chief=OrbitalElements(**d["chief"]),
            kind=roe.check_kind(d["kind"]),
            dt=float(d["dt"]),
            n_steps=int(d["n_steps"]),
            x0=np.asarray(d["x0"], dtype=float),
            xf=np.asarray(d["xf"], dtype=float),
            u_max=float(d["u_max"]),
            safety=SafetyParams(**d["safety"]),
            uncertainty=Uncertainty(**unc),
            j2=bool(d.get("j2", True)),
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> Problem:
        return cls.from_dict(json.loads(text))


# ----- the paper's table ---------------------------------------------------------------------


@dataclass(frozen=True)
class ScenarioSpec:
    """What a scenario fixes for every instance: Δt (s), the horizons N it draws from, the ROE
    set, the per-impulse bound ‖u_k‖ ≤ u_max (m/s) and the passive-safety geometry."""

    name: str
    dt: float
    horizons: tuple[int, ...]
    kind: str
    u_max: float
    safety: SafetyParams

    @property
    def tof_range_s(self) -> tuple[float, float]:
        """Shortest and longest flight time (N−1)·Δt over the horizons, s."""
        return (min(self.horizons) - 1) * self.dt, (max(self.horizons) - 1) * self.dt


@dataclass(frozen=True)
class ChiefGrid:
    """Values each chief element is drawn from (a m, angles rad), in the order they are drawn."""

    a: np.ndarray
    e: np.ndarray
    i: np.ndarray
    raan: np.ndarray
    argp: np.ndarray
    M: np.ndarray


@dataclass(frozen=True)
class OffsetGrid:
    """Elliptic initial state: deputy − chief element differences drawn from these values (a m,
    angles rad), and the fixed mean-anomaly offset dM (rad)."""

    da: np.ndarray
    de: np.ndarray
    di: np.ndarray
    draan: np.ndarray
    dargp: np.ndarray
    dM: float


@dataclass(frozen=True)
class LeoStartGrid:
    """LEO initial RTN state: centre plus one offset drawn from each grid (R and T m, vT m/s)."""

    r: tuple[float, np.ndarray]
    t: tuple[float, np.ndarray]
    vt: tuple[float, np.ndarray]

    @property
    def nominal_rtn(self) -> np.ndarray:
        """The centre state [R, T, N m; vR, vT, vN m/s]: 4 km below, 17.5 km behind, vT = 1.5 n·4 km."""
        return np.array([self.r[0], self.t[0], 0.0, 0.0, self.vt[0], 0.0])


LEO_CHIEF = OrbitalElements(
    6738.14e3,
    5.58e-4,
    np.radians(51.641),
    np.radians(301.037),
    np.radians(26.18),
    np.radians(68.23),
)
LEO = ScenarioSpec(
    "leo",
    dt=171.4,
    horizons=(30, 35, 40, 45, 50),
    kind="qns",
    u_max=5.0,
    safety=SafetyParams(
        tau_s=91.7 * 60, n_s=30, r_ae=1.0e3, r_koz=0.5e3, t_switch=77 * 60, relax_final=False
    ),
)
ELLIPTIC = ScenarioSpec(
    "elliptic",
    dt=440.8,
    horizons=(35, 38, 41, 44, 47, 50),
    kind="eroe",
    u_max=7.0,
    safety=SafetyParams(
        tau_s=360 * 60, n_s=30, r_ae=6.0e3, r_koz=1.0e3, t_switch=198 * 60, relax_final=True
    ),
)
SPECS: dict[str, ScenarioSpec] = {"leo": LEO, "elliptic": ELLIPTIC}
ELLIPTIC_CHIEF_GRID = ChiefGrid(
    a=np.linspace(6.5e6, 11e6, 10),
    e=np.linspace(1e-3, 0.35, 10),
    i=np.linspace(1e-3, np.pi - 1e-3, 10),
    raan=np.linspace(0, 9 * np.pi / 5, 10),
    argp=np.linspace(0, 9 * np.pi / 5, 10),
    M=np.linspace(0, 9 * np.pi / 5, 10),
)
ELLIPTIC_INITIAL_GRID = OffsetGrid(
    da=np.linspace(-20e3, -7e3, 10),
    de=np.linspace(-3e-4, 3e-4, 10),
    di=np.linspace(-6e-4, 6e-4, 10),
    draan=np.linspace(-3e-4, 3e-4, 10),
    dargp=np.linspace(-3e-3, 3e-3, 10),
    dM=-0.03,
)
LEO_INITIAL_RTN = LeoStartGrid(
    r=(-4.0e3, np.linspace(-1.4e3, 1.4e3, 1000)),
    t=(-17.5e3, np.linspace(-3.0e3, 3.0e3, 1000)),
    vt=(6.849, np.linspace(-1.0, 1.0, 100)),
)
LEO_TERMINAL_RTN = np.array(
    [
        [750.0, 0, 0, 0, 0, 0],
        [-750.0, 0, 0, 0, 0, 0],
        [0, 750.0, 0, 0, 0, 0],
        [0, -750.0, 0, 0, 0, 0],
    ]
)
ELLIPTIC_TERMINAL_RTN = np.array([0, 1.5e3, 0, 0, 0, 0])


START_FORMS = ("elements", "eroe")


@dataclass(frozen=True)
class Start:
    """The servicer's initial state relative to a target, in the form it was given, resolved per
    target by :meth:`x0`.

    ``"elements"``: mean element differences, servicer minus target: (δa m, δe, δi, δΩ, δω, δM
    rad). The form the elliptic randomization draws (``ELLIPTIC_INITIAL_GRID``), so the same
    offsets are the same kind of approach about every target: a catalog study's default.
    ``"eroe"``: a·eROE, m, fixed numbers in the eROE coordinates of whichever target. About
    another target than the one they were chosen for they are another geometry: the paper's
    representative a·eROE on a near-circular target is a relative eccentricity of 5·10⁻³ and a
    mean-anomaly offset of up to radians, far outside the trained range (docs/mission.md).
    """

    form: str
    values: tuple[float, ...]

    def __post_init__(self):
        if self.form not in START_FORMS:
            raise InputError(f"start form must be one of {START_FORMS}, got {self.form!r}")
        v = np.asarray(self.values, dtype=float)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise InputError(f"a start state is 6 finite numbers, got {list(self.values)}")
        object.__setattr__(self, "values", tuple(float(x) for x in v))

    def describe(self) -> str:
        """One line for a report: the values with their units."""
        if self.form == "eroe":
            return "a·eROE " + ", ".join(f"{v / 1e3:.3f}" for v in self.values) + " km"
        return "mean elements servicer − target: " + describe_offsets(np.array(self.values))

    def x0(self, chief: OrbitalElements) -> np.ndarray:
        """The servicer's a·eROE (m) at t0 about ``chief`` (mean elements, SI), shape (6,)."""
        if self.form == "eroe":
            return np.array(self.values)
        return offset_start(chief, np.array(self.values))


def describe_offsets(offsets: np.ndarray) -> str:
    """Element offsets (δa m, δe, δi, δΩ, δω, δM rad) as one line, angles in degrees."""
    v = offsets
    return f"δa = {v[0]:.1f} m, δe = {v[1]:.4g}, " + ", ".join(
        f"{n} = {np.degrees(x):.4f}°" for n, x in zip(("δi", "δΩ", "δω", "δM"), v[2:])
    )


def offset_start(chief: OrbitalElements, offsets: np.ndarray) -> np.ndarray:
    """a·eROE (m), shape (6,), of a servicer whose mean elements are ``chief``'s plus ``offsets``
    (δa m, δe, δi, δΩ, δω, δM rad), with the exact eROE definition (as the elliptic draws)."""
    da, de, di, draan, dargp, dM = offsets
    try:
        deputy = OrbitalElements(
            chief.a + da,
            chief.e + de,
            chief.i + di,
            chief.raan + draan,
            chief.argp + dargp,
            chief.M + dM,
        )
    except ValueError as exc:
        raise InputError(
            f"the start's element offsets give the servicer invalid elements: {exc}"
        ) from None
    return chief.a * roe.from_elements(chief, deputy, "eroe")


def element_offsets(chief: OrbitalElements, x0: np.ndarray) -> np.ndarray:
    """The servicer's mean elements minus ``chief``'s for a·eROE ``x0`` (m): (δa m, δe, δi, δΩ,
    δω, δM rad; angles wrapped to (−π, π]), shape (6,); the inverse of :func:`offset_start`."""
    c = chief
    d = roe.to_elements(c, np.asarray(x0, dtype=float) / c.a, "eroe")
    off = np.array(
        [d.a - c.a, d.e - c.e, d.i - c.i, d.raan - c.raan, d.argp - c.argp, d.M - c.M], dtype=float
    )
    off[3:] = np.pi - (np.pi - off[3:]) % (2 * np.pi)
    return off


@dataclass(frozen=True)
class TradeScenario:
    """A trade study's defaults: chief mean elements (SI), the servicer's a·eROE at t0 (m), the
    flight-time range (h) and the number of flight times."""

    chief: OrbitalElements
    x0: np.ndarray
    tof_h: tuple[float, float]
    count: int

    def element_offsets(self) -> np.ndarray:
        """x0 as mean element differences from ``chief`` (:func:`element_offsets`), shape (6,):
        the start a catalog study applies to every target."""
        return element_offsets(self.chief, self.x0)

    def start(self, chief: OrbitalElements | None = None) -> Start:
        """The default start about ``chief``: this scenario's own a·eROE about its own chief (the
        paper's numbers, exactly), else (another target, or None: many) its element offsets
        (:meth:`element_offsets`)."""
        if chief is not None and np.array_equal(chief.as_array(), self.chief.as_array()):
            return Start("eroe", tuple(self.x0))
        return Start("elements", tuple(self.element_offsets()))


REPRESENTATIVE = (
    TradeScenario(  # the paper's representative scenario (its Eq. "rep_scenario"), a·x_e(t0) in km
        chief=OrbitalElements(9.50e6, 0.195, 0.629, 0.0, 4.40, 2.51),
        x0=np.array([-15.1, -300.0, 53.1, -19.6, 3.05, -0.18]) * 1e3,
        tof_h=(4.16, 6.0),
        count=6,
    )
)


def spec(scenario: str) -> ScenarioSpec:
    """The table of ``scenario`` ("leo" or "elliptic")."""
    if scenario not in SPECS:
        raise InputError(f"unknown scenario {scenario!r}; expected one of {', '.join(SCENARIOS)}")
    return SPECS[scenario]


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
