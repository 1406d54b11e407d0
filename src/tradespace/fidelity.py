"""The two trajectory models an optimizer can fly on, and which one each use defaults to.

``mean-j2``: the exact secular-J2 relative motion (:mod:`tradespace.meanj2`) with passive safety
on the dense drift grid: what every command a user runs refines on and counts c₁ on. ``linear``:
the paper's LTV model (Φ, Γ, Ψ): its dataset labels and its ablations. The choice is made once per
problem by :meth:`tradespace.optimize.model.Model.build`; this module holds only the names, so the
command line can offer them without importing the solvers. Why two: docs/decisions/0001.
"""

FIDELITIES = ("linear", "mean-j2")
DEFAULT_FIDELITY = "mean-j2"
"""What `solve`, `pareto`, `sweep` and `evaluate` refine on and count c₁ on."""
PAPER_FIDELITY = "linear"
"""The paper's LTV model: what `dataset generate` labels on unless told otherwise."""
