"""Figures of an evaluation (matplotlib Agg, PNG), the paper's RQ1/RQ2 panels.

* success_rate.png — SCP success rate per CVX-c₁ bin, ART-SCP and CVX-SCP (bar labels: n).
* delta_j.png — violins of ΔJ = J_SCP − J_CVX (m/s) per bin, converged runs.
* iterations.png — violins of SCP iterations per bin, converged runs.
* cost_prediction.png — (J_ART − J_CVX) against (J* − J_CVX) with the region where ART is the
  better predictor shaded, and histograms of the relative offsets (J − J*)/J*.
* runtime.png — runtime (s) against the c₁ of each method's output.
* debris_elements.png — debris only: sampled chiefs (a–e coloured by i) over the filtered
  catalog, and normalized histograms of a, e, i.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tradespace.evaluation.summary import C1_BINS, bin_label, bin_of
from tradespace.mission.figures import COLORS
from tradespace.mission.pareto import LABELS
from tradespace.plotting import pyplot, save

SCP_METHODS = ("art_scp", "cvx_scp")


def _ok(records: list[dict]) -> list[dict]:
    return [r for r in records if r["status"] == "ok"]


def _per_bin(records: list[dict], method: str, key: str) -> list[np.ndarray]:
    """Values of ``method``'s ``key`` over its converged runs, one array per c₁ bin."""
    out: list[list[float]] = [[] for _ in C1_BINS]
    for r in records:
        if r[method]["converged"]:
            v = r[method]["cost"] - r["cvx"]["cost"] if key == "delta_j" else r[method][key]
            if (
                r["cvx"]["c1"] is not None
            ):  # unknown: the CVX trajectory leaves the exact model's domain
                out[bin_of(int(r["cvx"]["c1"]))].append(float(v))
    return [np.asarray(v) for v in out]


def success_rate(summary: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4))
    x = np.arange(len(summary["bins"]))
    for j, m in enumerate(SCP_METHODS):
        rates = [100 * (b[m]["success_rate"] or 0.0) for b in summary["bins"]]
        bars = ax.bar(x + (j - 0.5) * 0.38, rates, 0.38, color=COLORS[m], label=LABELS[m])
        if j == 0:
            for bar, b in zip(bars, summary["bins"]):
                ax.annotate(f"n={b['n']}", (bar.get_x() + 0.38, 101), ha="center", fontsize=7)
    ax.set_xticks(x, [b["label"] for b in summary["bins"]])
    ax.set_ylim(0, 108)
    ax.set_xlabel("c₁ of the CVX solution")
    ax.set_ylabel("SCP success rate [%]")
    ax.set_title(f"{summary['experiment']}: SCP convergence per c₁ bin")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return save(fig, path)


def _violins(records: list[dict], key: str, ylabel: str, title: str, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4))
    x = np.arange(len(C1_BINS))
    for j, m in enumerate(SCP_METHODS):
        data = _per_bin(records, m, key)
        pos = [xi + (j - 0.5) * 0.38 for xi, d in zip(x, data) if d.size]
        vals = [d for d in data if d.size]
        if vals:
            parts = ax.violinplot(vals, positions=pos, widths=0.34, showmedians=True)
            for body in parts["bodies"]:
                body.set_facecolor(COLORS[m])
                body.set_alpha(0.6)
        ax.plot([], [], color=COLORS[m], lw=6, alpha=0.6, label=LABELS[m])
    ax.set_xticks(x, [bin_label(lo, hi) for lo, hi in C1_BINS])
    ax.set_xlabel("c₁ of the CVX solution")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return save(fig, path)


def cost_prediction(records: list[dict], summary: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    rows = [
        row[1:] for row in _cost_rows(records)
    ]  # raw: the rollout's Δv (the paper's ART cost), if recorded
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    if rows:
        js, ja, jc, jd = np.array(rows).T
        x, y = js - jc, ja - jc
        lim = (
            max(float(np.percentile(np.abs(np.r_[x, y]), 99)), 1e-3) * 1.2
        )  # the 1 % outliers fall outside
        grid = np.linspace(-lim, lim, 201)
        # |y − x| < |x|: ART closer to J* than CVX (between y = 0 and y = 2x)
        ax1.fill_between(
            grid,
            np.minimum(0, 2 * grid),
            np.maximum(0, 2 * grid),
            color="tab:orange",
            alpha=0.15,
            label="ART closer to J*",
        )
        ax1.plot(grid, grid, "k--", lw=0.8, label="J_ART = J*")
        ax1.axhline(0, color="tab:gray", lw=0.8, label="J_ART = J_CVX")
        ax1.scatter(x, y, s=6, color="tab:blue", alpha=0.6)
        ax1.set_xlim(max(min(-0.05 * lim, float(x.min()) * 1.05), -lim), lim)
        ax1.set_ylim(-lim, lim)
        rel = [(ja - js) / js, (jd - js) / js, (jc - js) / js]
        bins = np.linspace(min(map(np.min, rel)), max(map(np.max, rel)), 40)
        for vals, colour, label in zip(
            rel,
            (COLORS["art"], "tab:red", COLORS["cvx"]),
            ("ART raw rollout", "ART after terminal closing", "CVX"),
        ):
            ax2.hist(vals, bins=bins, alpha=0.5, color=colour, label=label)
    frac = summary["cost_prediction"].get("fraction_art_raw_closer")
    ax1.set_xlabel("J* − J_CVX [m/s]")
    ax1.set_ylabel("J_ART (raw rollout) − J_CVX [m/s]")
    ax1.set_title(
        "cost prediction" + ("" if frac is None else f" (ART closer in {100 * frac:.0f} %)")
    )
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    ax2.axvline(0, color="k", lw=0.8)
    ax2.set_xlabel("(J − J*)/J*")
    ax2.set_ylabel("scenarios")
    ax2.set_title("relative offset from the best converged SCP cost")
    ax2.legend(fontsize=8)
    return save(fig, path)


def runtime(records: list[dict], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for m in ("cvx", "art", "cvx_scp", "art_scp"):
        pts = np.array(
            [(r[m]["c1"], r[m]["runtime_s"]) for r in records if r[m]["c1"] is not None],
            dtype=float,
        )
        if pts.size:
            jitter = np.random.default_rng(0).uniform(-0.25, 0.25, len(pts))
            ax.scatter(
                pts[:, 0] + jitter, pts[:, 1], s=6, alpha=0.5, color=COLORS[m], label=LABELS[m]
            )
    ax.set_yscale("log")
    ax.set_xlabel("c₁ of the method's trajectory")
    ax.set_ylabel("runtime [s] (ART: batched, per trajectory)")
    ax.set_title("runtime against constraint violation")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save(fig, path)


def debris_elements(pool: dict[str, np.ndarray], targets: list[dict], path: Path) -> Path:
    """``pool``: filtered catalog arrays a_km, e, i_deg; ``targets``: DebrisTarget.to_dict() rows."""
    plt = pyplot()
    ta = np.array([t["a_km"] for t in targets])
    te = np.array([t["e"] for t in targets])
    ti = np.array([t["i_deg"] for t in targets])
    fig = plt.figure(figsize=(12, 6.5))
    ax = fig.add_subplot(2, 3, (1, 2))
    ax.scatter(
        pool["a_km"], pool["e"], s=2, color="0.8", label=f"filtered catalog ({len(pool['a_km'])})"
    )
    sc = ax.scatter(ta, te, c=ti, s=9, cmap="viridis", label=f"sampled ({len(ta)})")
    fig.colorbar(sc, ax=ax, label="i [deg]")
    ax.set_yscale("log")
    ax.set_xlabel("a [km]")
    ax.set_ylabel("e")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("debris chiefs: log-density sampling over (a, e) cells")
    for k, (key, label, logx) in enumerate(
        (("a_km", "a [km]", False), ("e", "e", True), ("i_deg", "i [deg]", False))
    ):
        axh = fig.add_subplot(2, 3, 4 + k)
        vals = np.r_[pool[key], {"a_km": ta, "e": te, "i_deg": ti}[key]]
        bins = (
            np.geomspace(vals.min(), vals.max(), 30)
            if logx
            else np.linspace(vals.min(), vals.max(), 30)
        )
        axh.hist(pool[key], bins=bins, density=True, alpha=0.5, color="tab:gray", label="catalog")
        axh.hist(
            {"a_km": ta, "e": te, "i_deg": ti}[key],
            bins=bins,
            density=True,
            alpha=0.6,
            color="tab:blue",
            label="sampled",
        )
        if logx:
            axh.set_xscale("log")
        axh.set_xlabel(label)
        axh.legend(fontsize=7)
    return save(fig, path)


def _cost_rows(records: list[dict]) -> list[tuple]:
    """(index, J*, J_ART raw, J_CVX, J_ART delivered) of every scenario with a converged SCP (m/s)."""
    rows = []
    for r in records:
        conv = [r[m]["cost"] for m in SCP_METHODS if r[m]["converged"]]
        if conv and r["art"]["cost"] is not None:
            raw = r["art"].get("raw_cost")
            rows.append(
                (
                    r.get("index"),
                    min(conv),
                    r["art"]["cost"] if raw is None else raw,
                    r["cvx"]["cost"],
                    r["art"]["cost"],
                )
            )
    return rows


def _success_bars(summary: dict[str, Any]):
    """The SCP success rate (%) per c₁ bin of the CVX solution, one bar group per SCP method."""
    import plotly.graph_objects as go

    from tradespace.mission import interactive

    bars = go.Figure()
    for m in SCP_METHODS:
        bars.add_trace(
            go.Bar(
                x=[b["label"] for b in summary["bins"]],
                name=LABELS[m],
                marker_color=interactive.PLOTLY_COLORS[m],
                y=[100 * (b[m]["success_rate"] or 0.0) for b in summary["bins"]],
                customdata=[[b["n"], b[m]["n_converged"]] for b in summary["bins"]],
                hovertemplate=(
                    f"<b>{LABELS[m]}</b><br>c₁ bin %{{x}}<br>success %{{y:.1f}} % "
                    "(%{customdata[1]} of %{customdata[0]})<extra></extra>"
                ),
            )
        )
    bars.update_layout(
        barmode="group",
        title=f"{summary['experiment']}: SCP success per c₁ bin of the CVX solution",
        xaxis_title="c₁ of the CVX solution",
        yaxis_title="success rate [%]",
        height=460,
        template="plotly_white",
    )
    return bars


def _cost_scatter(records: list[dict]):
    """J_ART − J_CVX against J* − J_CVX (m/s) per scenario, with the lines y = x and y = 2x."""
    import plotly.graph_objects as go

    scatter = go.Figure()
    rows = _cost_rows(_ok(records))
    if rows:
        idx, js, ja, jc, jd = (np.array([r[k] for r in rows], dtype=float) for k in range(5))
        lim = float(np.percentile(np.abs(np.r_[js - jc, ja - jc]), 99)) * 1.2 or 1e-3
        scatter.add_trace(
            go.Scatter(
                x=[-lim, 0, lim],
                y=[-2 * lim, 0, 2 * lim],
                mode="lines",
                name="y = 2x",
                line=dict(color="#ff7f0e", dash="dot"),
                hoverinfo="skip",
            )
        )
        scatter.add_trace(
            go.Scatter(
                x=[-lim, lim],
                y=[-lim, lim],
                mode="lines",
                name="J_ART = J*",
                line=dict(color="black", dash="dash"),
                hoverinfo="skip",
            )
        )
        scatter.add_trace(
            go.Scatter(
                x=js - jc,
                y=ja - jc,
                mode="markers",
                name="scenarios",
                marker=dict(size=5, color="#1f77b4", opacity=0.6),
                customdata=np.stack([idx, js, ja, jc, jd], axis=1),
                hovertemplate=(
                    "scenario %{customdata[0]:.0f}<br>J* %{customdata[1]:.3f} m/s<br>ART raw %{customdata[2]:.3f}, "
                    "delivered %{customdata[4]:.3f}<br>CVX %{customdata[3]:.3f}<extra></extra>"
                ),
            )
        )
        scatter.update_xaxes(range=[-lim, lim])
        scatter.update_yaxes(range=[-lim, lim])
    scatter.update_layout(
        title="cost prediction: ART is the better predictor between y = 0 and y = 2x",
        xaxis_title="J* − J_CVX [m/s]",
        yaxis_title="J_ART (raw rollout) − J_CVX [m/s]",
        height=520,
        template="plotly_white",
    )
    return scatter


def write_html(
    records: list[dict], summary: dict[str, Any], markdown: str, files: list[Path], path: Path
) -> Path:
    """report.html of an evaluation: one self-contained page (offline) with interactive success rates
    per c₁ bin (hover: n and rate; click the legend to toggle a method), the cost prediction per
    scenario (hover: scenario, J*, J_ART, J_CVX), the summary tables and the PNG figures."""
    import base64
    import html

    from tradespace.atomic import atomic_write_text
    from tradespace.mission import interactive

    bars = _success_bars(summary)
    scatter = _cost_scatter(records)
    imgs = "".join(
        f'<figure><img alt="{html.escape(f.stem)}" src="data:image/png;base64,'
        f'{base64.b64encode(Path(f).read_bytes()).decode()}"/></figure>'
        for f in files
        if f.suffix == ".png"
    )
    body = f"""<h1>Evaluation: {html.escape(summary["experiment"])}, {summary["scenarios"]} scenarios (seed {summary["seed"]})</h1>
{interactive.div(bars, "success-per-bin")}
{interactive.div(scatter, "cost-prediction")}
<h2>Summary</h2>
<pre>{html.escape(markdown)}</pre>
<h2>Figures</h2>
{imgs}"""
    doc = interactive.page(
        f"tradespace evaluate: {summary['experiment']}",
        body,
        "pre { white-space: pre-wrap; font-size: 12px; }",
    )
    atomic_write_text(path, doc)
    return path


def write_all(
    records: list[dict],
    summary: dict[str, Any],
    out: Path,
    pool: dict[str, np.ndarray] | None = None,
    targets: list[dict] | None = None,
) -> list[Path]:
    """Every figure of the evaluation into ``out``; returns the paths."""
    ok = _ok(records)
    files = [
        success_rate(summary, out / "success_rate.png"),
        _violins(
            ok,
            "delta_j",
            "J_SCP − J_CVX [m/s]",
            "optimality gap to the CVX lower bound",
            out / "delta_j.png",
        ),
        _violins(
            ok, "iterations", "SCP iterations", "iterations to convergence", out / "iterations.png"
        ),
        cost_prediction(ok, summary, out / "cost_prediction.png"),
        runtime(ok, out / "runtime.png"),
    ]
    if pool is not None and targets:
        files.append(debris_elements(pool, targets, out / "debris_elements.png"))
    return files
