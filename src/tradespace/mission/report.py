"""Outputs of a trade study: the text table, ``pareto.json`` and one self-contained HTML report
(figures embedded as base64 PNG, no external files or scripts). :func:`render` draws the report's
figures, the PNG panels and the interactive ones, at once on forked local processes."""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from tradespace import __version__, jsonio, scenarios
from tradespace.atomic import atomic_write_text
from tradespace.mission import figures as panels
from tradespace.mission import interactive
from tradespace.mission.pareto import LABELS, METHODS, ParetoResult
from tradespace.optimize.closure import MARGIN_TOL_M, MISS_TOL_M
from tradespace.parallel import LocalPool, default_workers, fork_safe, run_tasks

# what render draws, the slowest first (the trajectories panel takes about as long as the others together)
_DRAWINGS = ("trajectories", "runtime", "interactive", "front")


def _fmt_method(r) -> tuple[str, str, str]:
    """(Δv, c₁, runtime) cells of one method."""
    if r is None:
        return "", "", ""
    dv = f"{r.cost:.3f}" if r.usable else r.status
    if r.usable and r.status not in ("optimal", "converged"):
        dv += "*"  # an SCP run that stopped without converging
    c1 = str(r.c1) if r.usable and r.c1 is not None else ""
    return dv, c1, f"{r.runtime_s * 1e3:.1f}"


def table(result: ParetoResult) -> tuple[list[str], list[list[str]]]:
    """Header and rows: flight time, N, then Δv [m/s], c₁, runtime [ms] per method, and for a
    refined method flown through two-body + J2 its terminal miss and drift margin [m]."""
    methods = [m for m in METHODS if any(p.method(m) is not None for p in result.points)]
    flown = {m for p in result.points for m in p.flown}
    header = ["t_f [h]", "N"]
    for m in methods:
        header += [f"{LABELS[m]} Δv", "c₁", "ms"] + (["miss m", "margin m"] if m in flown else [])
    rows = []
    for p in result.points:
        row = [f"{p.tof_h:.2f}", str(p.n_steps)]
        for m in methods:
            row += list(_fmt_method(p.method(m)))
            if m in flown:
                f = p.flown.get(m)
                row += (
                    ["", ""]
                    if f is None
                    else [f"{f.terminal_miss_m:.0f}", f"{f.min_drift_margin_m:.0f}"]
                )
        rows.append(row)
    return header, rows


def text_table(result: ParetoResult) -> str:
    header, rows = table(result)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    out = [line(header), line(["-" * w for w in widths])] + [line(r) for r in rows]
    return "\n".join(out)


_PHASES = {
    "cvx_and_art": "CVX and ART",
    "refinements": "refinements",
    "closure": "flights and closure",
}


def summary_lines(result: ParetoResult) -> list[str]:
    """A few sentences under the table: the cheapest safe point and the runtimes."""
    lines = []
    cheapest = result.cheapest()
    if cheapest is not None:
        p, m = cheapest
        lines.append(
            f"cheapest passively safe trajectory: {p.method(m).cost:.3f} m/s at t_f = {p.tof_h:.2f} h "
            f"(the best converged refinement at each flight time, whichever warm start reached it; "
            f"here {LABELS[m]})"
        )
    else:
        safe = [p for p in result.points if p.art is not None and p.art.usable and p.art.c1 == 0]
        if safe:
            best = min(safe, key=lambda p: p.art.cost)
            lines.append(
                f"no refined trajectory; cheapest passively safe ART rollout: {best.art.cost:.3f} m/s at "
                f"t_f = {best.tof_h:.2f} h"
            )
    flown = [f for p in result.points for f in p.flown.values()]
    if flown:
        miss = np.array([f.terminal_miss_m for f in flown])
        lines.append(
            f"flown through two-body + J2 from osculating states ({len(flown)} refined trajectories): "
            f"terminal miss median {np.median(miss):.0f} m (max {miss.max():.0f} m); smallest drift margin "
            f"to the active sphere {min(f.min_drift_margin_m for f in flown):.0f} m, to the keep-out zone "
            f"{min(f.koz_margin_m for f in flown):.0f} m (negative: a drift enters)"
        )
        rounds = [n for p in result.points for n in p.closure_rounds.values()]
        lines.append(
            f"osculating closure: {sum(n > 0 for n in rounds)} of {len(rounds)} re-solved on their flown "
            f"offsets (a terminal miss above {MISS_TOL_M:g} m or a drift margin {MARGIN_TOL_M:g} m below "
            f"the model's); the figures above are after it"
        )
    lines.append(
        f"ART: {len([p for p in result.points if p.art is not None])} trajectories in one batch, "
        f"{result.art_batch_runtime_s * 1e3:.0f} ms; whole study {result.total_runtime_s:.2f} s"
        + (
            " ("
            + ", ".join(
                f"{_PHASES[k]} {v:.2f} s" for k, v in result.timing_s.items() if k in _PHASES
            )
            + ")"
            if result.timing_s
            else ""
        )
    )
    scp = [
        p.method(m)
        for p in result.points
        for m in ("art_scp", "cvx_scp")
        if p.method(m) is not None
    ]
    if any(not r.converged for r in scp):
        lines.append(
            "* SCP stopped without converging (iteration limit or solver failure): not a certified optimum"
        )
    return lines


def json_text(result: ParetoResult) -> str:
    """pareto.json's content: strict JSON (a value that does not exist is null)."""
    return jsonio.dumps(result.to_dict()) + "\n"


def _draw(task: tuple[str, ParetoResult, Path]) -> tuple[str, object]:
    """One of :func:`render`'s drawings: (name, the PNG's path, or for "interactive" the ``<div>``s)."""
    name, result, out = task
    if name == "interactive":
        return name, interactive.pareto_figures(result)
    return name, panels.PANELS[name](result, out / panels.FILES[name])


def render(
    result: ParetoResult, out: Path, workers: int | None = None
) -> tuple[dict[str, Path], list[str]]:
    """The report's figures: the three PNG panels in ``out`` (:mod:`tradespace.mission.figures`,
    {name: path}) and the interactive ``<div>``s (:func:`interactive.pareto_figures`). Each is one
    task on forked local processes (``workers``, default all cores): matplotlib and plotly draw one
    figure at a time, so drawn in a row they took seconds. In this process, in order, with one worker or where a
    fork is not safe (:func:`tradespace.parallel.fork_safe`: a spawned worker's imports would cost
    more than the drawing)."""
    out = Path(out)
    tasks = [(name, result, out) for name in _DRAWINGS]
    n = min(default_workers() if workers is None else int(workers), len(tasks))
    if n > 1 and fork_safe():
        with LocalPool(n, fork=True) as pool:
            done = dict(run_tasks(_draw, tasks, pool=pool))
    else:
        done = dict(map(_draw, tasks))
    plots = done.pop("interactive")
    return {name: done[name] for name in panels.FILES}, plots


def _offsets_text(chief, x0) -> str:
    """x0 as element differences (δa m, δe, angles in degrees), or why not (the eROE map fails)."""
    try:
        d = scenarios.element_offsets(chief, x0)
    except ValueError as exc:
        return f"not representable as elements ({exc})"
    return scenarios.describe_offsets(d)


def write_html(
    result: ParetoResult, figures: dict[str, Path], path: Path, plots: list[str] | None = None
) -> Path:
    """report.html: the inputs, the table, the summary, the interactive figures (``plots``: the
    ``<div>``s of :func:`render`; drawn here if None) and the PNG ``figures`` embedded."""
    s = result.spec
    header, rows = table(result)
    esc = html.escape
    thead = "".join(f"<th>{esc(h)}</th>" for h in header)
    tbody = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    imgs = "".join(
        f'<figure><img alt="{esc(name)}" src="data:image/png;base64,'
        f'{base64.b64encode(Path(p).read_bytes()).decode()}"/><figcaption>{esc(name)}</figcaption></figure>'
        for name, p in figures.items()
    )
    c = s.chief
    inputs = [
        ("target", s.name),
        (
            "mean elements",
            f"a = {c.a / 1e3:.1f} km, e = {float(c.e):.4f}, i = {np.degrees(c.i):.3f}°, "
            f"Ω = {np.degrees(c.raan):.3f}°, ω = {np.degrees(c.argp):.3f}°, M = {np.degrees(c.M):.3f}°",
        ),
        ("initial a·eROE [km]", ", ".join(f"{v / 1e3:.3f}" for v in s.x0)),
        ("initial mean elements, servicer − target", _offsets_text(c, s.x0)),
        (
            "terminal waypoint RTN [km, m/s]",
            ", ".join(f"{v / 1e3:.3f}" for v in s.xf_rtn[:3])
            + "; "
            + ", ".join(f"{v:.3f}" for v in s.xf_rtn[3:]),
        ),
        (
            "flight times",
            f"{s.tof_min_s / 3600:.2f} .. {s.tof_max_s / 3600:.2f} h, {s.count} requested, "
            f"Δt = {s.dt:.1f} s, t_f = (N−1)·Δt",
        ),
        ("model", result.model),
        ("tradespace", __version__),
    ]
    dl = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in inputs)
    warn = "".join(f'<p class="warn">warning: {esc(w)}</p>' for w in result.warnings)
    notes = "".join(f"<p>{esc(line)}</p>" for line in summary_lines(result))
    plots = "".join(interactive.pareto_figures(result) if plots is None else plots)
    css = """td, th { text-align: right; } table { margin: 1em 0; }
table.inputs th, table.inputs td { text-align: left; }
.warn { color: #a00; font-weight: bold; }
figure { display: inline-block; margin: 0.5em; }"""
    body = f"""<h1>Δv–flight-time trade: {esc(s.name)}</h1>
{warn}
<table class="inputs">{dl}</table>
<h2>Results</h2>
<p>Δv in m/s (Σ‖Δv_k‖), c₁ = number of maneuvers whose passive-safety chance constraint is violated,
runtime in ms (ART: its share of one batched pass). CVX ignores safety: it is the lower bound that
initializes ART's reward-to-go. SCP = SCvx* with the chance constraints.</p>
<table><thead><tr>{thead}</tr></thead><tbody>{tbody}</tbody></table>
{notes}
<h2>Explore</h2>
{plots}
<h2>Figures</h2>
{imgs}"""
    doc = interactive.page(f"tradespace: {s.name}", body, css)
    atomic_write_text(path, doc)
    return path
