"""The paper's tables: what each scenario fixes (:class:`ScenarioSpec`: Δt, horizons, ROE set,
u_max, safety), the grids its instances are drawn from, and the representative trade scenario.

Values are the paper's Table "Domain randomization". Its flight times: "when N = 50, t_f =
140 min" (LEO, 49 × 171.4 s) and "360 min" (elliptic, 49 × 440.8 s); its representative range
4.16 h ≤ t_f ≤ 6.0 h is then exactly the trained horizons N = 35..50. LEO checks passive safety
after every maneuver k = 1..N; the elliptic scenario relaxes the last one (k = N), whose
post-maneuver state is the fixed terminal waypoint, as the paper does (docs/optimization.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradespace.errors import InputError
from tradespace.orbits import OrbitalElements
from tradespace.scenarios.problem import SafetyParams
from tradespace.scenarios.start import Start, element_offsets

SCENARIOS: tuple[str, ...] = ("leo", "elliptic")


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
