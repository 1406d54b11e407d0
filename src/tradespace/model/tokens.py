"""Trajectory → token arrays for ART: per step [g_k, x_k, r_k, c_k, (o_k), u_k].

g_k  goal: the terminal state x_f (a·ROE, m), held constant (the paper's stationary goal).
x_k  state (a·ROE, m).
r_k  reward-to-go as a vector: [−(Δv to go, m/s) = −Σ_{j≥k} ‖u_j‖, time to go N − k (steps)].
     The time to go is what lets one model serve every flight time.
c_k  constraint-to-go: the number of remaining steps j ≥ k whose chance constraint is violated.
o_k  the observation, the concatenation of
     - (elliptic only) the chief's mean elements at t_k as [a, e, sin i, cos i, sin Ω, cos Ω, sin ω,
       cos ω, sin M, cos M]: no 2π jumps;
     - (models with ``ARTConfig.zem``) the zero-effort miss T_k x_k − x_f (a·ROE, m), T_k = Φ_{N−2}⋯Φ_k
       the free drift from t_k to the last epoch t_{N−1}: where the servicer would arrive if it
       burned no more, relative to the waypoint. For an unconstrained minimum-energy transfer the
       optimal remaining impulses are linear in it, so it makes the remaining error visible to the
       model; it is computed with the very LTV matrices the rollout steps with.
u_k  control (RTN Δv, m/s).

Normalization (:class:`Normalization`, computed on the training split only and stored with every
checkpoint): states and goals by the training mean and standard deviation per component; controls
by their standard deviation (zero mean kept, so a zero burn stays zero); Δv-to-go by the mean
training cost; time and constraint to go by the context length; a by 10⁷ m; the zero-effort miss,
a difference of states, by the states' standard deviation (no mean).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from tradespace.errors import InputError
from tradespace.orbits import OrbitalElements, propagate_mean

OBS_DIM = 10  # the chief's part of o_k (elliptic)
ZEM_DIM = 6  # the zero-effort miss's part of o_k
A_SCALE = 1e7  # m, scale of a in the observation


@dataclass(frozen=True)
class Normalization:
    state_mean: tuple[float, ...]
    state_std: tuple[float, ...]
    control_std: tuple[float, ...]
    dv_scale: float  # m/s
    context: int  # steps: scale of the time and constraint to go

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Normalization:
        """The normalization a checkpoint stores, validated (InputError, a ValueError, naming the field,
        its value and the rule): state_mean 6 finite numbers, state_std 6 and control_std 3 finite
        numbers > 0, dv_scale finite > 0, context an integer ≥ 1; no field missing, none unknown.
        (A zero or NaN scale would turn every model input into NaN.)"""
        exact_fields(cls, d, "normalization")
        mean = _vector("state_mean", d["state_mean"], 6, positive=False)
        std = _vector("state_std", d["state_std"], 6, positive=True)
        cstd = _vector("control_std", d["control_std"], 3, positive=True)
        dv = d["dv_scale"]
        if not is_number(dv) or not math.isfinite(dv) or dv <= 0:
            raise InputError(
                f"normalization.dv_scale = {shown(dv)}: must be a finite number > 0 (m/s)"
            )
        ctx = d["context"]
        if not isinstance(ctx, int) or isinstance(ctx, bool) or ctx < 1:
            raise InputError(
                f"normalization.context = {shown(ctx)}: must be an integer >= 1 (steps)"
            )
        return cls(mean, std, cstd, float(dv), ctx)

    @classmethod
    def fit(
        cls, states: np.ndarray, controls: np.ndarray, costs: np.ndarray, context: int
    ) -> Normalization:
        """From training rows: states (R, 6) m, controls (R, 3) m/s, per-trajectory costs (M,) m/s."""
        sd = np.maximum(states.std(0), 1e-3)
        cd = np.maximum(np.sqrt(np.mean(controls**2, 0)), 1e-6)
        return cls(
            tuple(map(float, states.mean(0))),
            tuple(map(float, sd)),
            tuple(map(float, cd)),
            float(max(np.mean(costs), 1e-3)),
            int(context),
        )

    def state(self, x):
        return (x - np.asarray(self.state_mean)) / np.asarray(self.state_std)

    def state_inverse(self, z):
        return z * np.asarray(self.state_std) + np.asarray(self.state_mean)

    def zem(self, miss):
        """A zero-effort miss (..., 6) m, normalized: scaled by the states' deviation, not centred."""
        return np.asarray(miss) / np.asarray(self.state_std)

    def control(self, u):
        return u / np.asarray(self.control_std)

    def control_inverse(self, z):
        return z * np.asarray(self.control_std)

    def rtg(self, dv_to_go, steps_to_go):
        """(..., 2): [−Δv to go / dv_scale, steps to go / context]."""
        return np.stack(
            [-np.asarray(dv_to_go) / self.dv_scale, np.asarray(steps_to_go) / self.context], axis=-1
        )

    def ctg(self, violations_to_go):
        return (np.asarray(violations_to_go, dtype=float) / self.context)[..., None]


def exact_fields(cls, d, what: str) -> None:
    """``d`` is a JSON object with exactly the fields of dataclass ``cls`` (InputError naming ``what``)."""
    if not isinstance(d, dict):
        raise InputError(f"{what}: expected an object, got {shown(d)}")
    known = set(cls.__dataclass_fields__)
    unknown, missing = set(d) - known, known - set(d)
    if unknown:
        raise InputError(f"unknown {what} fields: {sorted(unknown)}")
    if missing:
        raise InputError(f"missing {what} fields: {sorted(missing)}")


def shown(v) -> str:
    """A config value as a message shows it: short and on one line."""
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def is_number(v) -> bool:
    """A real JSON number (int or float, not a bool); NaN and infinities are numbers here."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _vector(name: str, v, n: int, positive: bool) -> tuple[float, ...]:
    """``v`` as ``n`` finite floats (each > 0 with ``positive``), else InputError naming ``name``."""
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(is_number(x) for x in v):
        raise InputError(f"normalization.{name} = {shown(v)}: must be a list of {n} numbers")
    if not all(math.isfinite(x) for x in v):
        raise InputError(f"normalization.{name} = {shown(v)}: must be finite")
    if positive and not all(x > 0 for x in v):
        raise InputError(f"normalization.{name} = {shown(v)}: every entry must be > 0 (a scale)")
    return tuple(float(x) for x in v)


def observation_width(scenario: str, zem: bool) -> int:
    """The width of o_k: the chief's 10 elements for the elliptic scenario, plus 6 with the zero-effort miss."""
    return (OBS_DIM if scenario == "elliptic" else 0) + (ZEM_DIM if zem else 0)


def drift_to_end(stm: np.ndarray, n_steps: np.ndarray) -> np.ndarray:
    """T_k = Φ_{n−2}⋯Φ_k ``(M, N, 6, 6)``: the free drift from epoch k to each trajectory's last epoch
    n−1 (the identity at k ≥ n−1, padding included). stm ``(M, ≥ N−1, 6, 6)``, n_steps ``(M,)``."""
    M, N = len(n_steps), int(np.max(n_steps))
    n = np.asarray(n_steps)
    T = np.empty((M, N, 6, 6))
    T[:, N - 1] = np.eye(6)
    for k in range(N - 2, -1, -1):
        T[:, k] = np.where((k >= n - 1)[:, None, None], np.eye(6), T[:, k + 1] @ stm[:, k])
    return T


def zero_effort_miss(drift: np.ndarray, states: np.ndarray, xf: np.ndarray) -> np.ndarray:
    """T_k x_k − x_f ``(M, N, 6)`` m from drift (M, N, 6, 6) (:func:`drift_to_end`), states (M, N, 6) m
    and xf (M, 6) m: where each state would arrive with no more burns, relative to the waypoint."""
    return np.einsum("mkij,mkj->mki", drift, states) - np.asarray(xf)[:, None, :]


def observation(chief: np.ndarray, dt: np.ndarray, n_max: int) -> np.ndarray:
    """o_k ``(M, n_max, 10)`` from mean chief elements at t_1 ``(M, 6)`` and Δt ``(M,)`` s."""
    t = np.asarray(dt)[:, None] * np.arange(n_max)[None, :]
    oe = propagate_mean(OrbitalElements.from_array(np.asarray(chief)[:, None, :]), t)
    return np.stack(
        [
            np.asarray(oe.a) / A_SCALE,
            oe.e,
            np.sin(oe.i),
            np.cos(oe.i),
            np.sin(oe.raan),
            np.cos(oe.raan),
            np.sin(oe.argp),
            np.cos(oe.argp),
            np.sin(oe.M),
            np.cos(oe.M),
        ],
        axis=-1,
    )


@dataclass
class TokenArrays:
    """Normalized model inputs and targets for M trajectories padded to N steps (float32).

    goal, state (M, N, 6); rtg (M, N, 2); ctg (M, N, 1); obs (M, N, obs_dim) or None; control (M, N, 3);
    next_state (M, N, 6) the target of the state head (x_{k+1}; undefined at the last step);
    mask (M, N) real steps; next_mask (M, N) steps that have a next state.
    """

    goal: np.ndarray
    state: np.ndarray
    rtg: np.ndarray
    ctg: np.ndarray
    obs: np.ndarray | None
    control: np.ndarray
    next_state: np.ndarray
    mask: np.ndarray
    next_mask: np.ndarray

    def __len__(self) -> int:
        return int(self.state.shape[0])

    def take(self, idx) -> TokenArrays:
        return TokenArrays(
            *(
                None if a is None else a[idx]
                for a in (
                    self.goal,
                    self.state,
                    self.rtg,
                    self.ctg,
                    self.obs,
                    self.control,
                    self.next_state,
                    self.mask,
                    self.next_mask,
                )
            )
        )


def tokenize(
    states, controls, violated, mask, xf, norm: Normalization, chief=None, dt=None, drift=None
) -> TokenArrays:
    """Token arrays from padded trajectories: states (M, N, 6) m, controls (M, N, 3) m/s, violated (M, N),
    mask (M, N), xf (M, 6) m; chief (M, 6) and dt (M,) s give the chief's observation (elliptic);
    drift (M, N, 6, 6) (:func:`drift_to_end`) the zero-effort miss's."""
    M, N = mask.shape
    n = mask.sum(1)
    dv = np.linalg.norm(controls, axis=-1) * mask
    dv_to_go = np.cumsum(dv[:, ::-1], axis=1)[:, ::-1]
    steps_to_go = (n[:, None] - np.arange(N)[None, :]) * mask
    viol_to_go = np.cumsum((violated & mask)[:, ::-1], axis=1)[:, ::-1]
    goal = np.broadcast_to(norm.state(xf)[:, None, :], (M, N, 6)) * mask[..., None]
    state = norm.state(states) * mask[..., None]
    next_state = np.zeros_like(state)
    next_state[:, :-1] = state[:, 1:]
    next_mask = mask.copy()
    next_mask[np.arange(M), n - 1] = False
    parts = [] if chief is None else [observation(chief, dt, N)]
    if drift is not None:
        parts.append(norm.zem(zero_effort_miss(drift, states, xf)))
    obs = np.concatenate(parts, axis=-1) * mask[..., None] if parts else None
    f32 = lambda a: None if a is None else np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    return TokenArrays(
        f32(goal),
        f32(state),
        f32(norm.rtg(dv_to_go, steps_to_go) * mask[..., None]),
        f32(norm.ctg(viol_to_go) * mask[..., None]),
        f32(obs),
        f32(norm.control(controls) * mask[..., None]),
        f32(next_state),
        mask.astype(bool),
        next_mask.astype(bool),
    )
