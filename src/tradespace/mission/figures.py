"""Figures of a trade study (matplotlib, written to PNG): the paper's three panels.

* :func:`trajectories` — trajectories in the target's RT plane (R up, T right, km) with the
  approach-ellipsoid and keep-out circles, one colour per flight time; full view and a zoom on
  the safety domain, for ART and its refinement (or CVX without refinement).
* :func:`front` — Δv against flight time per method; hollow markers where c₁ > 0 (the chance
  constraints are violated), so the passively safe front is the filled one.
* :func:`runtime_violations` — runtime against c₁ per method: speed versus constraint satisfaction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tradespace.dynamics import coast_arcs
from tradespace.mission.pareto import LABELS, METHODS, ParetoResult
from tradespace.plotting import Margins, pyplot, save

COLORS = {"cvx": "tab:gray", "art": "tab:orange", "art_scp": "tab:blue", "cvx_scp": "tab:green"}
MARKERS = {"cvx": "s", "art": "o", "art_scp": "D", "cvx_scp": "^"}
MARGINS = Margins()  # fixed: these figures are drawn on every study (plotting.Margins)


def _legend(ax, **kw) -> None:
    """A legend where something is drawn (a study whose every flight time is infeasible draws nothing:
    matplotlib would warn on the user's terminal)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def trajectories(result: ParetoResult, path: Path) -> Path:
    plt = pyplot()
    methods = [
        m for m in ("art", "art_scp") if any(p.method(m) is not None for p in result.points)
    ] or ["cvx"]
    if methods == ["art"]:
        methods = ["cvx", "art"]
    safety = result.problems[0].safety
    fig, axes = plt.subplots(2, len(methods), figsize=(5.2 * len(methods), 8.4), squeeze=False)
    cmap = plt.get_cmap("viridis")
    tofs = np.array([p.tof_h for p in result.points])
    span = max(tofs.max() - tofs.min(), 1e-9)
    zoom = 2.5 * safety.r_ae / 1e3
    for col, m in enumerate(methods):
        for row in range(2):
            ax = axes[row, col]
            for p, prob, lin in zip(result.points, result.problems, result.lins):
                r = p.method(m)
                if r is None or not r.usable:
                    continue
                rtn = coast_arcs(lin, r.states, r.controls) / 1e3
                colour = cmap((p.tof_h - tofs.min()) / span)
                ax.plot(
                    rtn[:, 1],
                    rtn[:, 0],
                    color=colour,
                    lw=1.2,
                    label=f"{p.tof_h:.2f} h" if row == 0 else None,
                )
                imp = np.einsum("kij,kj->ki", lin.psi[:, :3], r.states) / 1e3
                ax.plot(imp[:, 1], imp[:, 0], ".", color=colour, ms=3)
            for radius, style, name in (
                (safety.r_ae, "--", "approach ellipsoid"),
                (safety.r_koz, "-", "keep-out zone"),
            ):
                circ = plt.Circle(
                    (0, 0),
                    radius / 1e3,
                    fill=False,
                    ls=style,
                    color="tab:red",
                    lw=1.2,
                    label=name if row == 1 else None,
                )
                ax.add_patch(circ)
            ax.plot(0, 0, "k+", ms=8)
            ax.set_aspect("equal", adjustable="box" if row == 1 else "datalim")
            if row == 1:
                ax.set_xlim(-zoom, zoom)
                ax.set_ylim(-zoom, zoom)
                ax.set_title(f"{LABELS[m]}: zoom on the safety domain")
            else:
                ax.set_title(f"{LABELS[m]} trajectories (RT plane)")
            ax.set_xlabel("T (along-track) [km]")
            ax.set_ylabel("R (radial) [km]")
            ax.grid(alpha=0.3)
            _legend(ax, fontsize=7, loc="best")
    return save(fig, path, margins=MARGINS)


def front(result: ParetoResult, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for m in METHODS:
        pts = [
            (p.tof_h, p.method(m))
            for p in result.points
            if p.method(m) is not None and p.method(m).usable
        ]
        if not pts:
            continue
        t = np.array([a for a, _ in pts])
        dv = np.array([r.cost for _, r in pts])
        safe = np.array([r.c1 == 0 for _, r in pts])
        ax.plot(t, dv, "-", color=COLORS[m], lw=1, alpha=0.7)
        ax.plot(
            t[safe], dv[safe], MARKERS[m], color=COLORS[m], label=LABELS[m] if safe.any() else None
        )
        ax.plot(
            t[~safe],
            dv[~safe],
            MARKERS[m],
            mfc="none",
            color=COLORS[m],
            label=f"{LABELS[m]} (c₁ > 0)" if (~safe).any() else None,
        )
    best = [
        (p.tof_h, p.method(m).cost) for p in result.points if (m := p.best_refined()) is not None
    ]
    if best:
        ax.plot(
            *zip(*best),
            "-",
            color="black",
            lw=2.2,
            alpha=0.5,
            zorder=0,
            label="front: best converged safe refinement",
        )
    ax.set_xlabel("flight time [h]")
    ax.set_ylabel("Δv = Σ‖Δv_k‖ [m/s]")
    ax.set_title("Δv against flight time (filled: passively safe)")
    ax.grid(alpha=0.3)
    _legend(ax, fontsize=8)
    return save(fig, path, margins=MARGINS)


def runtime_violations(result: ParetoResult, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for m in METHODS:
        rs = [p.method(m) for p in result.points if p.method(m) is not None and p.method(m).usable]
        if rs:
            ax.scatter(
                [r.runtime_s for r in rs],
                [r.c1 for r in rs],
                marker=MARKERS[m],
                color=COLORS[m],
                label=LABELS[m],
                alpha=0.8,
            )
    ax.set_xscale("log")
    ax.set_xlabel("runtime per trajectory [s] (ART: its share of the batch)")
    ax.set_ylabel("constraint violations c₁")
    ax.set_title("Runtime against constraint violation")
    ax.grid(alpha=0.3, which="both")
    _legend(ax, fontsize=8)
    return save(fig, path, margins=MARGINS)


# the three panels by name, and their files (tradespace.mission.report.render draws them, with the
# interactive figures, at once)
PANELS = {"trajectories": trajectories, "front": front, "runtime": runtime_violations}
FILES = {
    "trajectories": "trajectories_rt.png",
    "front": "pareto_front.png",
    "runtime": "runtime_violations.png",
}
