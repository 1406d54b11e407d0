"""Nonlinear flight: two-body + J2 integration of spacecraft, one-orbit means, impulses flown.

The package's one home for full nonlinear propagation (the truth the linear ROE model is checked
against). Units are SI throughout: m, s, rad, m/s; ECI states r (m), v (m/s); a·ROE in m (ROE
themselves are dimensionless).

* :mod:`~tradespace.flight.integrate`: :func:`integrate_bodies` flies M independent bodies as one
  6M-state system (``solve_ivp``, DOP853), so all take the same steps; :func:`integrate_pair`
  flies chief and deputy backwards and forwards from t = 0 with dense output
  (:class:`PairTrajectory`: mean extraction, ``tradespace.verification``);
  :func:`propagate_bodies` samples M bodies on a uniform grid, each flown alone by the same method
  compiled (:func:`tradespace.flight_loops.fly_bodies`): every flight below flies it.
* :mod:`~tradespace.flight.means`: :func:`one_orbit_means`, centred one-period moving averages of
  the osculating chief elements and of the osculating ROE at any epochs (:func:`averaging_window`
  picks the period), and :func:`osculating_start`, the osculating chief and ROE whose one-orbit
  means are given ones.
* :mod:`~tradespace.flight.flown`: :func:`fly_controlled_batch`, the one impulse loop (burns in the
  chief's RTN frame, coasts flown) for B sequences from one start (a trade study's flight times),
  :func:`fly_controlled` its batch of one (the export's ephemerides); :func:`fly_batch` /
  :func:`fly`, impulse sequences flown with the free drift after every constrained maneuver
  (:class:`FlownPath`), and :func:`fly_impulses`, one summarized (:class:`NonlinearCheck`, the
  evaluation's nonlinear check).
"""

from tradespace.flight.flown import (
    FLIGHT_SAMPLES,
    SEGMENT_SAMPLES,
    FlownPath,
    NonlinearCheck,
    fly,
    fly_batch,
    fly_controlled,
    fly_controlled_batch,
    fly_impulses,
    start_states,
)
from tradespace.flight.integrate import (
    PairTrajectory,
    integrate_bodies,
    integrate_pair,
    propagate_bodies,
)
from tradespace.flight.means import WINDOWS, averaging_window, one_orbit_means, osculating_start

__all__ = [
    "integrate_bodies",
    "PairTrajectory",
    "integrate_pair",
    "propagate_bodies",
    "WINDOWS",
    "averaging_window",
    "one_orbit_means",
    "osculating_start",
    "NonlinearCheck",
    "fly_impulses",
    "fly",
    "fly_batch",
    "fly_controlled_batch",
    "fly_controlled",
    "start_states",
    "FlownPath",
    "SEGMENT_SAMPLES",
    "FLIGHT_SAMPLES",
]
