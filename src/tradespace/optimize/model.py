"""One problem's models: its LTV dynamics, the trajectory model the optimizers fly, its safety model.

Every optimizer whose answer depends on the fidelity takes a :class:`Model` (SCvx*, the safety
repair, the osculating closure); the relaxation is the LTV model's and takes ``(problem, lin)``.
The fidelity (:mod:`tradespace.fidelity`) is chosen here and only here: ``mean-j2`` (the default
of every user command) flies the controls on the exact secular-J2 relative motion
(:class:`tradespace.meanj2.MeanJ2Dynamics`, single shooting) and checks the drifts on it;
``linear`` is the paper's LTV model (Φ, Γ, Ψ). Why two: the paper's labels and the shipped
models' data are LTV, what a user flies is not (docs/decisions/0001).

    m = Model.build(problem)                 # fidelity "mean-j2"
    m.lin, m.motion, m.safety                # LTV model, trajectory model, SafetyModel (built on first use)
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tradespace.dynamics import LinearDynamics
from tradespace.errors import InputError
from tradespace.fidelity import DEFAULT_FIDELITY, FIDELITIES
from tradespace.optimize.safety import DRIFT_OVERSAMPLE, SafetyModel
from tradespace.scenarios import Problem


class Motion:
    """The trajectory model controls are flown on: the LTV model (``exact`` None: x_{k+1} =
    Φ_k (x_k + Γ_k u_k)), or the exact secular-J2 one (single shooting: the states are always the
    propagation of the controls). Units: states a·ROE m ``(N, 6)``, controls RTN m/s ``(N, 3)``."""

    def __init__(self, problem: Problem, lin: LinearDynamics, exact):
        self.problem, self.lin, self.exact = problem, lin, exact

    def propagate(self, controls: np.ndarray) -> np.ndarray:
        """States (N, 6) of ``controls`` (N, 3) from the problem's x0."""
        if self.exact is None:
            return self.lin.propagate(self.problem.x0, controls)
        return self.exact.propagate(self.problem.x0, controls)

    def arrival(self, x, u) -> np.ndarray:
        """The post-maneuver state at the last epoch (6,): what must equal x_f."""
        if self.exact is None:
            return x[-1] + self.lin.cim[-1] @ u[-1]
        return self.exact.impulse(self.problem.n_steps - 1, x[-1], u[-1])

    def terminal_sensitivity(self, x_ref, u_ref) -> np.ndarray:
        """∂x⁺_{N−1}/∂u ``(6, 3N)`` of the exact model at a reference (single shooting: every
        control moves the arrival through the steps after it)."""
        J = self.exact.jacobians(x_ref, u_ref)
        n = self.problem.n_steps
        T, cols = J.d_plus_dx[-1], [J.d_plus_du[-1]]
        for k in range(n - 2, -1, -1):
            cols.append(T @ J.B[k])
            T = T @ J.A[k]
        return np.concatenate(cols[::-1], axis=1)


class Model:
    """A problem with its models (see the module docstring).

    problem: the :class:`tradespace.scenarios.Problem`; lin: its :class:`LinearDynamics` (the
    relaxation, the ART rollout and the covariance use it at every fidelity); motion: the
    :class:`Motion` SCvx*, the safety repair and the osculating closure fly on; safety: the
    :class:`SafetyModel` (its drift positions on the same model), built on first use because the
    dense drift grid costs ≈ 80 ms and the relaxation does not need it.
    """

    def __init__(
        self,
        problem: Problem,
        lin: LinearDynamics,
        fidelity: str,
        oversample: int,
        exact=None,
        safety: SafetyModel | None = None,
        parent: Model | None = None,
    ):
        self.problem, self.lin, self.fidelity, self.oversample = problem, lin, fidelity, oversample
        self.motion = Motion(problem, lin, exact)
        self._safety, self._parent = safety, parent

    @classmethod
    def build(
        cls,
        problem: Problem,
        fidelity: str = DEFAULT_FIDELITY,
        lin: LinearDynamics | None = None,
        oversample: int = DRIFT_OVERSAMPLE,
    ) -> Model:
        """The models of ``problem`` at ``fidelity`` (one of ``FIDELITIES``); ``lin``: its dynamics
        if already discretized; ``oversample``: dense drift epochs per interval of the paper's grid
        (1: the paper's N_s epochs, as the linear dataset labels use)."""
        from tradespace.meanj2 import MeanJ2Dynamics

        if fidelity not in FIDELITIES:
            raise InputError(f"fidelity must be one of {', '.join(FIDELITIES)}, got {fidelity!r}")
        if int(oversample) != oversample or oversample < 1:
            raise InputError(f"oversample must be an integer >= 1, got {oversample!r}")
        lin = problem.dynamics() if lin is None else lin
        exact = MeanJ2Dynamics(lin) if fidelity == "mean-j2" else None
        return cls(problem, lin, fidelity, int(oversample), exact)

    @property
    def exact(self):
        """The exact secular-J2 dynamics, or None on the LTV model."""
        return self.motion.exact

    @property
    def safety(self) -> SafetyModel:
        """The :class:`SafetyModel`, built on first use: the one of the model this one was cut from
        (the same object on the same horizon: x0 and x_f do not enter it; sliced on a shorter one),
        else built."""
        if self._safety is None:
            parent = self._parent
            if parent is None:
                self._safety = SafetyModel.build(
                    self.problem, self.lin, exact=self.exact, oversample=self.oversample
                )
            elif parent.problem.n_steps == self.problem.n_steps:
                self._safety = parent.safety
            else:
                self._safety = parent.safety.prefix(self.problem, self.lin, self.exact)
            self._parent = None
        return self._safety

    def prefix(self, problem: Problem) -> Model:
        """The model of ``problem``, which shares this one's chief, Δt, ROE set, safety and
        uncertainty and has at most its horizon (the flight times of one target, or problems that
        differ only in their start and waypoint): the dynamics and the safety model are this one's,
        sliced to the horizon (step k depends only on t_k), and never rebuilt."""
        if problem is self.problem:
            return self
        if problem.n_steps == self.problem.n_steps:  # the same grid: everything but x0, x_f shared
            return Model(problem, self.lin, self.fidelity, self.oversample, self.exact, parent=self)
        lin = self.lin.prefix(problem.n_steps)
        exact = None if self.exact is None else self.exact.prefix(lin)
        return Model(problem, lin, self.fidelity, self.oversample, exact, parent=self)

    def biased(self, xf: np.ndarray, position_bias: np.ndarray | None) -> Model:
        """This model with the waypoint moved to ``xf`` (a·ROE m) and every drift position offset by
        ``position_bias`` ``(K, M, 3)`` m (None: no offset): the osculating closure's re-solve."""
        return Model(
            replace(self.problem, xf=np.asarray(xf, dtype=float)),
            self.lin,
            self.fidelity,
            self.oversample,
            self.exact,
            self.safety.with_bias(position_bias),
        )

    def __getstate__(self):
        state = dict(self.__dict__)
        if state["_parent"] is not None:  # a worker gets the sliced safety model, not the parent's
            state["_safety"], state["_parent"] = self.safety, None
        return state
