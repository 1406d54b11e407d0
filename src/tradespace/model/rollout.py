"""Batched autoregressive ART rollout with the dynamics in the loop.

For B problems at once (different horizons, even different chiefs), step k:
feed [g, x_k, r_k, c_k = 0, (o_k: the chief's elements, the zero-effort miss of x_k, as the model
was trained)] → the control head gives u_k (clipped to ‖u‖ ≤ u_max) →
x_{k+1} = Φ_k (x_k + Γ_k u_k) with the very matrices the optimizer uses → feed u_k. The RTG starts
at the CVX optimum of each problem (a lower bound on its cost) and is decremented by ‖u_k‖; the
time to go counts down; the CTG is held at zero (condition on a violation-free future). Shorter
problems are padded at the end: under causal attention their finished rows never influence the
others, and a key/value cache makes every step cost O(tokens so far).

Final step: autoregression leaves a terminal miss (the errors of every predicted impulse drift
along-track). The trajectory is closed by correcting the last m impulses so that x_N + Γ_N u_N = x_f
holds exactly (6 equations, 3m unknowns), so what SCP receives is dynamically feasible and reaches
the waypoint. Default m = the whole horizon. Measured on 20 LEO instances with a half-trained model
(raw miss 1.8 km, least-norm closing): m = 3 tripled the Δv (3.1× CVX) and SCP then converged in
85 % of cases; m = 10 gave 1.65× and 95 %; m = N gave 1.22× (raw rollout: 1.14×) and 95 % in fewer
iterations. How the correction is chosen (``closing``, default "least-dv": ART's burns re-balanced,
idle epochs kept idle, rather than the least-norm δu) is in :func:`_close_terminal`.
``close_terminal = 0`` returns the raw rollout. The closing breaks much of the rollout's passive
safety; the product's pipeline (:mod:`tradespace.mission.pipeline`) then repairs each closed
trajectory against its safety model (:mod:`tradespace.optimize.repair`): this module knows only
the dynamics.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from tradespace.dynamics import LinearDynamics, propagate, stack, step
from tradespace.errors import InputError
from tradespace.model.checkpoint import Checkpoint
from tradespace.model.tokens import ZEM_DIM, drift_to_end, observation, zero_effort_miss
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
    violations: np.ndarray | None = None  # (B,) c₁ per trajectory, with ``rollout(..., violations=True)``
    backend: str = "eager"  # how the network's step ran: "onnx" or "eager"
    timing: dict[str, float] | None = None  # s: setup, network, loop (dynamics, RTG, clipping), closing, c1

    def reordered(self, rows: np.ndarray) -> "RolloutResult":
        """The same batch with its trajectories in the order ``rows`` (indices into this one)."""
        pick = lambda a: None if a is None else a[rows]  # noqa: E731
        return RolloutResult(self.states[rows], self.controls[rows], self.n_steps[rows], self.dv[rows],
                             self.terminal_error[rows], self.runtime_s, self.dv_raw[rows], pick(self.violations),
                             self.backend, self.timing)

    def tensor(self) -> np.ndarray:
        """The batch as one (B, N_max, 9) array: [x (a·ROE, m), u (RTN Δv, m/s)] per step, zero-padded."""
        return np.concatenate([self.states, self.controls], axis=-1)

    def solution(self, b: int) -> Solution:
        n = int(self.n_steps[b])
        return Solution(method="art", status="optimal", states=self.states[b, :n].copy(),
                        controls=self.controls[b, :n].copy(), cost=float(self.dv[b]),
                        runtime_s=self.runtime_s / len(self.n_steps))


def _arrival(x_last: np.ndarray, cim_last: np.ndarray, u_last: np.ndarray) -> np.ndarray:
    """The post-maneuver state at the last epoch, x_N + Γ_N u_N ``(B, 6)``: what must equal x_f."""
    return x_last + np.einsum("bij,bj->bi", cim_last, u_last)


CLOSINGS = ("least-dv", "least-norm")
_IDLE_WEIGHT = 0.02  # least-dv: weight of an idle epoch, as a fraction of the trajectory's mean impulse
# least-dv: reweighted steps per model scenario, each chosen by the closed-loop score on 300
# validation scenarios of seed 4242 (docs/model.md, "The least-dv closing, iterated"): 4 for the
# elliptic model (the score fell on elliptic and debris), 1 for LEO (ART's Δv got closer, but
# ART-SCP converged 4 times fewer and the score rose). 1 for both until the twelfth session.
LEAST_DV_STEPS: dict[str, int] = {"leo": 1, "elliptic": 4}


def _least_norm(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least-norm solutions x of A x = b, A ``(G, 6, k)`` of full row rank, b ``(G, 6)``: Aᵀ(AAᵀ)⁻¹b
    through the 6 × 6 normal matrices (a tenth of the time of the pseudo-inverse's SVD of A), with
    the pseudo-inverse for a batch where one of them is singular."""
    try:
        return np.einsum("gji,gj->gi", A, np.linalg.solve(A @ A.transpose(0, 2, 1), b[..., None])[..., 0])
    except np.linalg.LinAlgError:
        return np.einsum("gij,gj->gi", np.linalg.pinv(A), b)


def _close_terminal(stm: np.ndarray, cim: np.ndarray, x0: np.ndarray, u: np.ndarray, xf: np.ndarray,
                    m: int, closing: str = "least-dv", steps: int = 1) -> np.ndarray:
    """The last m impulses of G same-horizon trajectories corrected so that x_N + Γ_N u_N = x_f
    holds exactly. stm (G, N−1, 6, 6), cim (G, N, 6, 3), x0/xf (G, 6), u (G, N, 3) m/s.

    ``closing``:

    * "least-norm": the correction δ of least Σ‖δ_j‖². It spreads over every epoch, and each idle
      epoch then gets a new small burn: on 40 elliptic validation problems (seed 4242,
      benchmarks/art_levers.py) it added 0.35–0.7 m/s to the rollout's Δv.
    * "least-dv" (default): iteratively reweighted least squares for the minimum-fuel controls
      that reach the waypoint, started from ART's own burns. Each step takes the controls u′ of
      least Σ‖u′_j‖²/w_j that reach it, with w_j = ‖u_j‖ + 2 % of the mean impulse of the previous
      step's controls u (ART's at the first); the first step is the minimizer of the second-order
      expansion of the delivered Δv, Σ‖u_j + δ_j‖ ≈ Σ ‖u_j‖ + û_j·δ_j + ‖δ_j‖²/2w_j, under the
      terminal equality. ART's burn pattern is kept (idle epochs stay nearly idle: their weight
      is small at every step), and its magnitudes are re-balanced. ``steps`` of them
      (``LEAST_DV_STEPS`` per model scenario): more steps lower the delivered Δv towards the
      least-fuel plan on ART's burn epochs, which is below the refined (safe) cost where ART's
      burns are unsafe. On 300 validation scenarios
      (seed 4242) the mean absolute distance of the delivered Δv from the best refined cost was,
      for 1 / 2 / 4 / 8 steps, 0.300 / 0.269 / 0.262 / 0.278 m/s on elliptic (CVX 0.375) and
      0.236 / 0.182 / 0.153 / 0.141 on debris (CVX 0.121); least-norm was 3× worse than one step.
    """
    G, n = u.shape[:2]
    m = min(m, n)
    # effect of u_j on z = x_{N-1} + Γ_{N-1} u_{N-1}: T_j Γ_j with T_j = Φ_{N-2}⋯Φ_j (T_{N-1} = I)
    T = np.broadcast_to(np.eye(6), (G, 6, 6))
    cols = []
    for j in range(n - 1, n - 1 - m, -1):
        cols.append(T @ cim[:, j])
        if j > 0:
            T = T @ stm[:, j - 1]
    A = np.concatenate(cols[::-1], axis=2)  # (G, 6, 3m) for u_{N-m} .. u_{N-1}
    miss = _arrival(propagate(stm, cim, x0, u)[:, -1], cim[:, n - 1], u[:, n - 1]) - xf
    out = u.copy()
    if closing == "least-norm":
        out[:, n - m:] -= _least_norm(A, miss).reshape(G, m, 3)
        return out
    target = np.einsum("gij,gj->gi", A, u[:, n - m:].reshape(G, 3 * m)) - miss  # what the m impulses must do
    v = u[:, n - m:]
    for _ in range(steps):  # each step reweighted by the last one's burns
        mag = np.linalg.norm(v, axis=2)  # (G, m)
        root = np.repeat(np.sqrt(mag + _IDLE_WEIGHT * mag.mean(axis=1, keepdims=True) + 1e-12), 3, axis=1)  # W^(1/2)
        v = (root * _least_norm(A * root[:, None, :], target)).reshape(G, m, 3)
    out[:, n - m:] = v
    return out


def rollout(ckpt: Checkpoint, problems: list[Problem], rtg0: np.ndarray, lins: list[LinearDynamics] | None = None,
            close_terminal: int | None = None, device: str = "cpu", precision: str = "fp32",
            violations: bool = False, backend: str = "auto", closing: str = "least-dv",
            closing_steps: int | None = None) -> RolloutResult:
    """Roll out ART on ``problems``; ``rtg0`` (B,) m/s initial reward-to-go (the CVX optima).

    ``backend``: how the network's step runs (:func:`tradespace.model.compiled.decoder`): "auto"
    (ONNX Runtime for small CPU fp32 batches, where it is the faster, else eager torch), "onnx" or "eager". ``precision``: "fp32"
    (default: a trajectory's result depends on its batch mates only through float32 rounding in the
    kernels, ~1e-6 relative), or "bf16" (eager torch under autocast; faster only on CPUs with AMX,
    controls change by ~1e-3 relative). ``closing_steps``: the reweighted steps of the "least-dv"
    closing (:func:`_close_terminal`; default: the model scenario's ``LEAST_DV_STEPS``).
    ``violations``: also evaluate c₁ of every (closed) trajectory with its passive-safety model
    (about 10 ms per trajectory). ``RolloutResult.timing``
    splits the wall time into the network, the loop around it, the terminal closing and c₁.
    """
    from tradespace.model.compiled import decoder

    if precision not in ("fp32", "bf16"):
        raise InputError(f"precision must be 'fp32' or 'bf16', got {precision!r}")
    if closing not in CLOSINGS:
        raise InputError(f"closing must be one of {', '.join(CLOSINGS)}, got {closing!r}")
    closing_steps = LEAST_DV_STEPS.get(ckpt.scenario, 1) if closing_steps is None else closing_steps
    if isinstance(closing_steps, bool) or not isinstance(closing_steps, int) or closing_steps < 1:
        raise InputError(f"closing_steps must be an integer >= 1, got {closing_steps!r}")
    t0 = time.perf_counter()
    lins = [p.dynamics() for p in problems] if lins is None else lins
    order = np.argsort([-p.n_steps for p in problems], kind="stable")  # longest horizon first (see below)
    sort = lambda items: [items[i] for i in order]  # noqa: E731
    dec = decoder(ckpt, len(problems), backend, device, precision)
    r = _rollout_sorted(ckpt, dec, sort(problems), np.asarray(rtg0, dtype=float)[order], sort(lins), close_terminal,
                        violations, closing, closing_steps, t0)
    return r.reordered(np.argsort(order))


def _rollout_sorted(ckpt: Checkpoint, dec, problems: list[Problem], rtg0: np.ndarray, lins: list[LinearDynamics],
                    close_terminal: int | None, violations: bool, closing: str, closing_steps: int,
                    t0: float) -> RolloutResult:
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
    obs = np.zeros((B, N, 0), np.float32) if cfg.obs_dim else None
    if cfg.obs_dim - ZEM_DIM * cfg.zem:
        obs = observation(np.stack([p.chief.as_array() for p in problems]), np.array([p.dt for p in problems]),
                          N).astype(np.float32)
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
            o = np.concatenate([o, f32(norm.zem(zero_effort_miss(drift[:live, k: k + 1], xs[:, None], xf[:live])[:, 0]))],
                               axis=1)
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
    term = np.linalg.norm(_arrival(states[rows, last], cim[rows, last], controls[rows, last]) - xf, axis=1)
    if close_terminal is None or close_terminal > 0:
        for horizon in np.unique(n):  # trajectories of one horizon are closed together
            g = np.flatnonzero(n == horizon)
            m = int(horizon) if close_terminal is None else close_terminal
            controls[g, :horizon] = _close_terminal(stm[g, : horizon - 1], cim[g, :horizon], x0[g],
                                                    controls[g, :horizon], xf[g], m, closing, closing_steps)
    states = propagate(stm, cim, x0, controls)
    states[np.arange(N)[None, :] >= n[:, None]] = 0.0
    dv = np.linalg.norm(controls, axis=2).sum(1)
    t3 = time.perf_counter()
    c1 = None
    if violations:
        from tradespace.optimize.safety import SafetyModel

        c1 = np.array([SafetyModel.build(p, lin).evaluate(states[b, : n[b]], controls[b, : n[b]]).c1
                       for b, (p, lin) in enumerate(zip(problems, lins))])
    t4 = time.perf_counter()
    timing = {"setup": t_loop0 - t0, "network": t_net, "loop": t_loop, "closing": t3 - t2, "c1": t4 - t3}
    return RolloutResult(states, controls, n, dv, term, t4 - t0, dv_raw, c1, dec.name, timing)
