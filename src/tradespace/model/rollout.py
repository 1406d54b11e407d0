"""Batched autoregressive ART rollout with the dynamics in the loop.

For B problems at once (different horizons, even different chiefs), step k:
feed [g, x_k, r_k, c_k = 0, (o_k: the chief's elements, the zero-effort miss of x_k, as the model
was trained)] → the control head gives u_k (clipped to ‖u‖ ≤ u_max) →
x_{k+1} = Φ_k (x_k + Γ_k u_k) with the very matrices the optimizer uses → feed u_k. The RTG starts
at the CVX optimum of each problem (a lower bound on its cost) and is decremented by ‖u_k‖; the
time to go counts down; the CTG is held at zero (condition on a violation-free future). Shorter
problems are padded at the end: under causal attention their finished rows never influence the
others, and a key/value cache makes every step cost O(tokens so far).

Final step: the terminal closing (:func:`tradespace.optimize.closing.close_terminal`, the last
``close_terminal`` impulses, default all of them) puts the arrival on the waypoint exactly, so what
the repair and SCvx* receive reaches it; ``close_terminal = 0`` returns the raw rollout. This module
knows only the LTV dynamics: the pipeline (:mod:`tradespace.mission.pipeline`) repairs each closed
trajectory against its safety model. Units: states a·ROE m, controls RTN m/s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from tradespace.dynamics import LinearDynamics, propagate, stack, step
from tradespace.errors import InputError
from tradespace.model.checkpoint import Checkpoint
from tradespace.model.config import ARTConfig
from tradespace.model.tokens import (
    ZEM_DIM,
    Normalization,
    drift_to_end,
    observation,
    zero_effort_miss,
)
from tradespace.optimize import closing as terminal
from tradespace.optimize.result import Solution
from tradespace.scenarios import Problem


@dataclass
class RolloutResult:
    """B rolled-out trajectories padded to N_max: states (B, N_max, 6) m, controls (B, N_max, 3) m/s,
    n_steps (B,), dv (B,) m/s; before the terminal closing: dv_raw (B,) m/s (the model's own Δv, the
    paper's "ART-inferred cost") and terminal_error (B,) m; runtime_s (whole batch)."""

    states: np.ndarray
    controls: np.ndarray
    n_steps: np.ndarray
    dv: np.ndarray
    terminal_error: np.ndarray
    runtime_s: float
    dv_raw: np.ndarray
    backend: str = "eager"  # how the network's step ran: "onnx" or "eager"
    # s: setup, network, loop (dynamics, RTG, clipping), closing
    timing: dict[str, float] | None = None

    def reordered(self, rows: np.ndarray) -> RolloutResult:
        """The same batch with its trajectories in the order ``rows`` (indices into this one)."""
        return RolloutResult(
            self.states[rows],
            self.controls[rows],
            self.n_steps[rows],
            self.dv[rows],
            self.terminal_error[rows],
            self.runtime_s,
            self.dv_raw[rows],
            self.backend,
            self.timing,
        )

    def tensor(self) -> np.ndarray:
        """The batch as one (B, N_max, 9) array: [x (a·ROE, m), u (RTN Δv, m/s)] per step, zero-padded."""
        return np.concatenate([self.states, self.controls], axis=-1)

    def solution(self, b: int) -> Solution:
        n = int(self.n_steps[b])
        return Solution(
            method="art",
            status="optimal",
            states=self.states[b, :n].copy(),
            controls=self.controls[b, :n].copy(),
            cost=float(self.dv[b]),
            runtime_s=self.runtime_s / len(self.n_steps),
        )


def rollout(
    ckpt: Checkpoint,
    problems: list[Problem],
    rtg0: np.ndarray,
    lins: list[LinearDynamics] | None = None,
    close_terminal: int | None = None,
    device: str = "cpu",
    precision: str = "fp32",
    backend: str = "auto",
    closing: str = "least-dv",
    closing_steps: int | None = None,
) -> RolloutResult:
    """Roll out ART on ``problems``; ``rtg0`` (B,) m/s initial reward-to-go (the CVX optima).

    ``backend``: how the network's step runs (:func:`tradespace.model.compiled.decoder`): "auto"
    (ONNX Runtime for small CPU fp32 batches, where it is the faster, else eager torch), "onnx" or
    "eager". ``precision``: "fp32"
    (default: a trajectory's result depends on its batch mates only through float32 rounding in the
    kernels, ~1e-6 relative), or "bf16" (eager torch under autocast; faster only on CPUs with AMX,
    controls change by ~1e-3 relative). ``closing_steps``: the reweighted steps of the "least-dv"
    closing (:func:`tradespace.optimize.closing.close_terminal`; default: the model scenario's
    ``LEAST_DV_STEPS``). ``RolloutResult.timing`` splits the wall time into the network, the loop
    around it and the terminal closing.
    """
    from tradespace.model.compiled import decoder

    if precision not in ("fp32", "bf16"):
        raise InputError(f"precision must be 'fp32' or 'bf16', got {precision!r}")
    if closing not in terminal.CLOSINGS:
        raise InputError(f"closing must be one of {', '.join(terminal.CLOSINGS)}, got {closing!r}")
    closing_steps = (
        terminal.LEAST_DV_STEPS.get(ckpt.scenario, 1) if closing_steps is None else closing_steps
    )
    if isinstance(closing_steps, bool) or not isinstance(closing_steps, int) or closing_steps < 1:
        raise InputError(f"closing_steps must be an integer >= 1, got {closing_steps!r}")
    t0 = time.perf_counter()
    lins = [p.dynamics() for p in problems] if lins is None else lins
    order = np.argsort(
        [-p.n_steps for p in problems], kind="stable"
    )  # longest horizon first (see below)
    sort = lambda items: [items[i] for i in order]  # noqa: E731
    dec = decoder(ckpt, len(problems), backend, device, precision)
    r = _rollout_sorted(
        ckpt,
        dec,
        sort(problems),
        np.asarray(rtg0, dtype=float)[order],
        sort(lins),
        close_terminal,
        closing,
        closing_steps,
        t0,
    )
    return r.reordered(np.argsort(order))


def _rollout_sorted(
    ckpt: Checkpoint,
    dec,
    problems: list[Problem],
    rtg0: np.ndarray,
    lins: list[LinearDynamics],
    close_terminal: int | None,
    closing: str,
    closing_steps: int,
    t0: float,
) -> RolloutResult:
    """:func:`rollout` on problems ordered by horizon, longest first; ``dec`` the network's step."""
    norm, cfg = ckpt.norm, ckpt.config
    B = len(problems)
    n = np.array([p.n_steps for p in problems])
    N = int(n.max())
    cfg.check_horizon(N)
    stm, cim = stack(lins, N)
    x0 = np.stack([p.x0 for p in problems]).astype(float)
    xf = np.stack([p.xf for p in problems])
    u_max = np.array([p.u_max for p in problems])
    obs = _observations(cfg, problems, N)
    drift = drift_to_end(stm, n) if cfg.zem else None
    f32 = lambda a: np.asarray(a, dtype=np.float32)  # noqa: E731  (the network's inputs)
    goal = f32(norm.state(xf))
    ctg = np.zeros((B, 1), np.float32)
    x = x0.copy()
    states = np.zeros((B, N, 6))
    controls = np.zeros((B, N, 3))
    rtg = rtg0.copy()
    cache = dec.new_cache(B, N * cfg.tokens_per_step)
    # The rows are sorted by horizon, longest first, so the rows still flying are always the first
    # ``live``: a trajectory whose horizon has ended leaves the batch and its cache (a prefix view,
    # no copy), and mixed horizons cost what each horizon does. Each row's controls depend on its
    # batch mates only through float32 rounding (see the docstring).
    live = B
    u_prev = None
    t_net = 0.0
    t_loop0 = time.perf_counter()
    for k in range(N):
        states[:, k] = x
        if n[live - 1] <= k:
            live = int(np.count_nonzero(n > k))
            cache.keep(live)
            u_prev = u_prev[:live]
        xs = x[:live]
        r = f32(norm.rtg(rtg[:live], n[:live] - k))
        t1 = time.perf_counter()
        o = None if obs is None else obs[:live, k]
        if drift is not None:  # the zero-effort miss of this step's state
            o = np.concatenate([o, _zem(norm, drift[:live, k : k + 1], xs, xf[:live])], axis=1)
        u_n = dec.step(cache, k, goal[:live], f32(norm.state(xs)), r, ctg[:live], o, u_prev)
        t_net += time.perf_counter() - t1
        u = norm.control_inverse(u_n.astype(float))
        mag = np.linalg.norm(u, axis=1)
        scale = np.minimum(1.0, u_max[:live] / np.maximum(mag, 1e-12))
        u *= scale[:, None]
        controls[:live, k] = u
        u_prev = f32(norm.control(u))
        rtg[:live] = np.maximum(rtg[:live] - mag * scale, 0.0)
        x = step(stm[:, k], cim[:, k], x, controls[:, k])
    t_loop = time.perf_counter() - t_loop0 - t_net
    t2 = time.perf_counter()
    last = n - 1
    rows = np.arange(B)
    dv_raw = np.linalg.norm(controls, axis=2).sum(1)
    term = np.linalg.norm(
        terminal.arrival(states[rows, last], cim[rows, last], controls[rows, last]) - xf, axis=1
    )
    states = _close(stm, cim, x0, controls, xf, n, close_terminal, closing, closing_steps)
    dv = np.linalg.norm(controls, axis=2).sum(1)
    t3 = time.perf_counter()
    timing = {"setup": t_loop0 - t0, "network": t_net, "loop": t_loop, "closing": t3 - t2}
    return RolloutResult(states, controls, n, dv, term, t3 - t0, dv_raw, dec.name, timing)


def _observations(cfg: ARTConfig, problems: list[Problem], N: int) -> np.ndarray | None:
    """The observation of every step but its zero-effort miss, (B, N, obs_dim − 6·zem) float32:
    the chief's elements and Δt where the model observes them, else (B, N, 0) for a zem-only
    model, or None for a model without observations."""
    B = len(problems)
    obs = np.zeros((B, N, 0), np.float32) if cfg.obs_dim else None
    if cfg.obs_dim - ZEM_DIM * cfg.zem:
        obs = observation(
            np.stack([p.chief.as_array() for p in problems]), np.array([p.dt for p in problems]), N
        ).astype(np.float32)
    return obs


def _zem(norm: Normalization, drift: np.ndarray, xs: np.ndarray, xf: np.ndarray) -> np.ndarray:
    """The normalized zero-effort miss of the states ``xs`` (L, 6) m, float32 (L, 6), from their
    drift maps to the last epoch ``drift`` (L, 1, 6, 6) and waypoints ``xf`` (L, 6) m."""
    return np.asarray(norm.zem(zero_effort_miss(drift, xs[:, None], xf)[:, 0]), dtype=np.float32)


def _close(
    stm: np.ndarray,
    cim: np.ndarray,
    x0: np.ndarray,
    controls: np.ndarray,
    xf: np.ndarray,
    n: np.ndarray,
    close_terminal: int | None,
    closing: str,
    closing_steps: int,
) -> np.ndarray:
    """The terminal closing of the rolled-out ``controls`` (B, N, 3) m/s, in place (the last
    ``close_terminal`` impulses, None: all; 0: none), and the states flown with them (B, N, 6) m,
    zero past each horizon ``n``."""
    if close_terminal is None or close_terminal > 0:
        for horizon in np.unique(n):  # trajectories of one horizon are closed together
            g = np.flatnonzero(n == horizon)
            m = int(horizon) if close_terminal is None else close_terminal
            controls[g, :horizon] = terminal.close_terminal(
                stm[g, : horizon - 1],
                cim[g, :horizon],
                x0[g],
                controls[g, :horizon],
                xf[g],
                m,
                closing,
                closing_steps,
            )
    states = propagate(stm, cim, x0, controls)
    N = controls.shape[1]
    states[np.arange(N)[None, :] >= n[:, None]] = 0.0
    return states
