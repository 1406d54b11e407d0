"""The paper's two rendezvous scenarios (LEO, elliptic) and their seeded domain randomization.

A :class:`Problem` is plain data: chief mean elements, ROE kind, time grid, boundary states (a·ROE,
m), control bound, the passive-safety geometry and the uncertainty model. It round-trips through
JSON. :func:`sample` draws instance ``index`` of a scenario from ``(seed, index)`` alone, so any
instance can be regenerated without the ones before it.

Values are the paper's Table "Domain randomization" and its appendix "Uncertainty models". Choices
where the paper is open are documented in docs/optimization.md and in the modules:

* :mod:`.problem`: :class:`Problem`, :class:`SafetyParams`, :class:`Uncertainty`.
* :mod:`.tables`: the paper's tables (:class:`ScenarioSpec`, the grids, ``LEO``, ``ELLIPTIC``,
  ``REPRESENTATIVE``).
* :mod:`.start`: the servicer's start relative to a target (:class:`Start`, element offsets).
* :mod:`.sampling`: :func:`sample`, :func:`elliptic_problem`, :func:`continuous_chief`.
"""

from tradespace.scenarios.problem import Problem, SafetyParams, Uncertainty
from tradespace.scenarios.sampling import (
    CHIEF_DRAWS,
    check_chiefs,
    continuous_chief,
    elliptic_problem,
    sample,
)
from tradespace.scenarios.start import (
    START_FORMS,
    Start,
    describe_offsets,
    element_offsets,
    offset_start,
)
from tradespace.scenarios.tables import (
    ELLIPTIC,
    ELLIPTIC_CHIEF_GRID,
    ELLIPTIC_INITIAL_GRID,
    ELLIPTIC_TERMINAL_RTN,
    LEO,
    LEO_CHIEF,
    LEO_INITIAL_RTN,
    LEO_TERMINAL_RTN,
    REPRESENTATIVE,
    SCENARIOS,
    SPECS,
    ChiefGrid,
    LeoStartGrid,
    OffsetGrid,
    ScenarioSpec,
    TradeScenario,
    spec,
)

__all__ = [
    "CHIEF_DRAWS",
    "ELLIPTIC",
    "ELLIPTIC_CHIEF_GRID",
    "ELLIPTIC_INITIAL_GRID",
    "ELLIPTIC_TERMINAL_RTN",
    "LEO",
    "LEO_CHIEF",
    "LEO_INITIAL_RTN",
    "LEO_TERMINAL_RTN",
    "REPRESENTATIVE",
    "SCENARIOS",
    "SPECS",
    "START_FORMS",
    "ChiefGrid",
    "LeoStartGrid",
    "OffsetGrid",
    "Problem",
    "SafetyParams",
    "ScenarioSpec",
    "Start",
    "TradeScenario",
    "Uncertainty",
    "check_chiefs",
    "continuous_chief",
    "describe_offsets",
    "element_offsets",
    "elliptic_problem",
    "offset_start",
    "sample",
    "spec",
]
