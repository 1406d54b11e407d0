"""Interactive figures (plotly) for the HTML reports: one self-contained file, offline.

plotly.js is inlined once per report (:func:`page`), so a report opens anywhere without a network;
each figure is a ``<div>`` (:func:`div`). Legends toggle methods (click) or isolate one (double
click); hovering a point shows its numbers; dragging zooms (double click resets). The PNG figures
stay beside them for papers.

* :func:`pareto_figures`: Δv against flight time per method (hover: Δv, c₁, runtime, flight time,
  N) and the trajectories in the target's RT plane with the keep-out zone and the approach
  ellipsoid drawn to scale (zoom into the safety domain).
* :func:`sweep_figure`: the catalog's targets in (a, e), coloured by their best Δv (hover: name,
  NORAD id, best Δv and its flight time).
"""

from __future__ import annotations

import numpy as np

PLOTLY_COLORS = {"cvx": "#7f7f7f", "art": "#ff7f0e", "art_scp": "#1f77b4", "cvx_scp": "#2ca02c"}
SYMBOLS = {"cvx": "square", "art": "circle", "art_scp": "diamond", "cvx_scp": "triangle-up"}


def page_script() -> str:
    """The ``<script>`` that carries plotly.js (≈ 4.6 MB; once per report)."""
    from plotly.offline import get_plotlyjs

    return f'<script type="text/javascript">{get_plotlyjs()}</script>'


BASE_CSS = (
    "body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }\n"
    "table { border-collapse: collapse; } td, th { border: 1px solid #ccc; padding: 3px 8px; }\n"
    "img { max-width: 100%; }"
)


def page(title: str, body: str, css: str = "") -> str:
    """A whole report: one offline HTML document with plotly.js inside, the common style plus ``css``,
    and ``body`` (HTML). ``title`` is text (escaped here)."""
    import html

    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>\n'
        f"{page_script()}\n<style>\n{BASE_CSS}\n{css}\n</style></head><body>\n{body}\n</body></html>\n"
    )


def div(fig, div_id: str) -> str:
    """One figure as a ``<div>`` for a page that already holds plotly.js (:func:`page_script`)."""
    return fig.to_html(
        full_html=False,
        include_plotlyjs=False,
        div_id=div_id,
        config={"displaylogo": False, "responsive": True},
    )


def pareto_figures(result) -> list[str]:
    """The trade study's interactive figures (``result``: a ParetoResult) as ``<div>``s."""
    return [div(_front_figure(result), "pareto-front"), div(_rt_figure(result), "trajectories-rt")]


def _front_figure(result):
    """Δv (m/s) against flight time (h) per method, and the front of the best safe refinements."""
    import plotly.graph_objects as go

    from tradespace.mission.pareto import LABELS, METHODS

    front = go.Figure()
    for m in METHODS:
        pts = [
            (p, p.method(m))
            for p in result.points
            if p.method(m) is not None and p.method(m).usable
        ]
        if not pts:
            continue
        front.add_trace(
            go.Scatter(
                x=[p.tof_h for p, _ in pts],
                y=[r.cost for _, r in pts],
                name=LABELS[m],
                mode="lines+markers",
                line=dict(color=PLOTLY_COLORS[m], width=1),
                marker=dict(
                    symbol=[SYMBOLS[m] if r.c1 == 0 else SYMBOLS[m] + "-open" for _, r in pts],
                    size=10,
                    color=PLOTLY_COLORS[m],
                ),
                customdata=[
                    [r.c1, 1e3 * r.runtime_s, p.n_steps, "yes" if r.c1 == 0 else "no"]
                    for p, r in pts
                ],
                hovertemplate=(
                    f"<b>{LABELS[m]}</b><br>flight time %{{x:.2f}} h (N = %{{customdata[2]}})<br>"
                    "Δv %{y:.3f} m/s<br>c₁ = %{customdata[0]} (passively safe: %{customdata[3]})<br>"
                    "runtime %{customdata[1]:.1f} ms<extra></extra>"
                ),
            )
        )
    best = [(p, m) for p in result.points if (m := p.best_refined()) is not None]
    if best:
        front.add_trace(
            go.Scatter(
                x=[p.tof_h for p, _ in best],
                y=[p.method(m).cost for p, m in best],
                mode="lines",
                name="front: best converged safe refinement",
                line=dict(color="black", width=5),
                opacity=0.35,
                customdata=[LABELS[m] for _, m in best],
                hovertemplate="<b>front</b><br>%{x:.2f} h: %{y:.3f} m/s (%{customdata})<extra></extra>",
            )
        )
    front.update_layout(
        title="Δv against flight time (filled: passively safe, c₁ = 0; click the legend to toggle)",
        xaxis_title="flight time [h]",
        yaxis_title="Δv = Σ‖Δv_k‖ [m/s]",
        height=480,
        template="plotly_white",
    )
    return front


def _rt_figure(result):
    """The trajectories in the target's RT plane (km), with the safety domain drawn to scale."""
    import plotly.graph_objects as go

    from tradespace.dynamics import coast_arcs
    from tradespace.mission.pareto import LABELS, METHODS

    rt = go.Figure()
    safety = result.problems[0].safety
    for m in METHODS:
        first = True
        for p, lin in zip(result.points, result.lins):
            r = p.method(m)
            if r is None or not r.usable:
                continue
            rtn = coast_arcs(lin, r.states, r.controls) / 1e3
            rt.add_trace(
                go.Scatter(
                    x=rtn[:, 1],
                    y=rtn[:, 0],
                    mode="lines",
                    name=LABELS[m],
                    legendgroup=m,
                    showlegend=first,
                    line=dict(color=PLOTLY_COLORS[m], width=1.2),
                    hovertemplate=f"{LABELS[m]}, t_f {p.tof_h:.2f} h<br>T %{{x:.3f}} km<br>R %{{y:.3f}} km<extra></extra>",  # noqa: E501
                )
            )
            first = False
    for radius, dash, name in (
        (safety.r_ae, "dash", "approach ellipsoid"),
        (safety.r_koz, "solid", "keep-out zone"),
    ):
        th = np.linspace(0, 2 * np.pi, 181)
        rt.add_trace(
            go.Scatter(
                x=radius / 1e3 * np.cos(th),
                y=radius / 1e3 * np.sin(th),
                mode="lines",
                name=name,
                line=dict(color="#d62728", dash=dash),
                hoverinfo="name",
            )
        )
    zoom = 2.5 * safety.r_ae / 1e3
    rt.update_layout(
        title="Trajectories in the target's RT plane (drag to zoom; the safety domain is at the origin)",
        xaxis_title="T (along-track) [km]",
        yaxis_title="R (radial) [km]",
        height=600,
        template="plotly_white",
        updatemenus=[
            dict(
                type="buttons",
                direction="left",
                x=0,
                y=1.12,
                buttons=[
                    dict(
                        label="whole approach",
                        method="relayout",
                        args=[{"xaxis.autorange": True, "yaxis.autorange": True}],
                    ),
                    dict(
                        label="safety domain",
                        method="relayout",
                        args=[{"xaxis.range": [-zoom, zoom], "yaxis.range": [-zoom, zoom]}],
                    ),
                ],
            )
        ],
    )
    rt.update_yaxes(scaleanchor="x", scaleratio=1)
    return rt


def sweep_figure(result) -> str:
    """The targets of a sweep (``result``: a SweepResult) in (a, e), coloured by best Δv, as a ``<div>``."""
    import plotly.graph_objects as go

    best = [t.best() for t in result.targets]
    ok = [k for k, (dv, _) in enumerate(best) if np.isfinite(dv)]
    bad = [k for k, (dv, _) in enumerate(best) if not np.isfinite(dv)]
    fig = go.Figure()
    targets = result.targets
    fig.add_trace(
        go.Scatter(
            x=[targets[k].a_km for k in ok],
            y=[targets[k].e for k in ok],
            mode="markers",
            name="targets",
            marker=dict(
                color=[best[k][0] for k in ok],
                colorscale="Viridis",
                reversescale=True,
                size=8,
                colorbar=dict(title="best Δv [m/s]"),
            ),
            customdata=[[targets[k].name, targets[k].norad_id, best[k][0], best[k][1]] for k in ok],
            hovertemplate=(
                "<b>%{customdata[0]}</b> (NORAD %{customdata[1]})<br>a %{x:.1f} km, e %{y:.4f}<br>"
                "best Δv %{customdata[2]:.3f} m/s at %{customdata[3]:.2f} h<extra></extra>"
            ),
        )
    )
    if bad:
        fig.add_trace(
            go.Scatter(
                x=[targets[k].a_km for k in bad],
                y=[targets[k].e for k in bad],
                mode="markers",
                name="no feasible flight time",
                marker=dict(symbol="x", color="#d62728", size=8),
                customdata=[[targets[k].name, targets[k].norad_id] for k in bad],
                hovertemplate="<b>%{customdata[0]}</b> (NORAD %{customdata[1]})<extra></extra>",
            )
        )
    fig.update_layout(
        title=f"{len(targets)} candidate targets (hover for name, NORAD id, best Δv)",
        xaxis_title="a [km]",
        yaxis_title="e",
        height=560,
        template="plotly_white",
    )
    return div(fig, "sweep-targets")
