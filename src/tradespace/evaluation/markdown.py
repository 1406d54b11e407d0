"""Markdown tables of an evaluation summary (:func:`tradespace.evaluation.summary.summarize`).

:func:`results_markdown` is what ``tradespace evaluate`` prints and what docs/results.md shows:
per c₁ bin, overall, cost prediction, the checks and the targets. Costs in m/s, runtimes in s.
"""

from __future__ import annotations

import json
from typing import Any


def _fmt(x: Any, spec: str = ".3f") -> str:
    """``x`` formatted with ``spec``; "–" for None."""
    return "–" if x is None else format(x, spec)


def _pct(x: float | None) -> str:
    """A fraction as a percentage with one decimal; "–" for None."""
    return "–" if x is None else f"{100 * x:.1f} %"


def results_markdown(summary: dict[str, Any]) -> str:
    """Markdown tables of a summary (per c₁ bin, overall, cost prediction, checks, targets)."""
    lines = _bin_table(summary) + _overall_table(summary) + _cost_lines(summary["cost_prediction"])
    lines += _check_lines(summary.get("checks", {})) + _target_table(summary["targets"])
    return "\n".join(lines) + "\n"


def _bin_table(s: dict[str, Any]) -> list[str]:
    """Heading line and the per-c₁-bin table: success, median ΔJ and iterations of both SCP methods."""
    lines = [
        f"### {s['experiment']}: {s['evaluated']} scenarios (seed {s.get('seed')}, "
        f"{s['cvx_failed']} CVX failures, {s['failed']} failed)",
        "",
        "| CVX c1 | n | success ART-SCP | success CVX-SCP | median ΔJ ART-SCP [m/s] | median ΔJ CVX-SCP [m/s] "
        "| median iter. ART-SCP | median iter. CVX-SCP |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for b in s["bins"]:
        a, c = b["art_scp"], b["cvx_scp"]
        lines.append(
            f"| {b['label']} | {b['n']} | {_pct(a['success_rate'])} | {_pct(c['success_rate'])} | "
            f"{_fmt(a['median_delta_j'])} | {_fmt(c['median_delta_j'])} | {_fmt(a['median_iterations'], '.1f')} "
            f"| {_fmt(c['median_iterations'], '.1f')} |"
        )
    return lines


def _overall_table(s: dict[str, Any]) -> list[str]:
    """The overall ART-SCP / CVX-SCP table (success, costs, ΔJ, iterations, median runtime)."""
    lines = ["", "| overall | ART-SCP | CVX-SCP |", "|---|---:|---:|"]
    rows = [
        ("success rate", "success_rate", _pct),
        ("converged", "n_converged", lambda x: str(x)),
        ("converged from the second start", "n_restarted", lambda x: "–" if x is None else str(x)),
        ("median cost, both converged [m/s]", "median_cost_both", _fmt),
        ("median cost, own converged [m/s]", "median_cost", _fmt),
        ("median ΔJ, both converged [m/s]", "median_delta_j_both", _fmt),
        ("median iterations, both converged", "median_iterations_both", lambda x: _fmt(x, ".1f")),
        ("median iterations, own converged", "median_iterations", lambda x: _fmt(x, ".1f")),
    ]
    for label, key, f in rows:
        lines.append(f"| {label} | {f(s['art_scp'].get(key))} | {f(s['cvx_scp'].get(key))} |")
    lines.append(
        f"| median runtime [s] | {_fmt(s['runtime']['art_scp']['median'], '.3f')} | "
        f"{_fmt(s['runtime']['cvx_scp']['median'], '.3f')} |"
    )
    return lines


def _cost_lines(cp: dict[str, Any]) -> list[str]:
    """The cost-prediction table (ART, raw ART rollout, CVX against J*) and its closing sentence."""
    return [
        "",
        f"Cost prediction ({cp['n']} scenarios with a converged SCP; J* = lowest converged SCP cost):",
        "",
        "| predictor | median (J − J*)/J* | mean (J − J*)/J* | mean abs offset [m/s] |",
        "|---|---:|---:|---:|",
        f"| ART | {_fmt(cp['art_relative_offset']['median'], '.4f')} | {_fmt(cp['art_relative_offset']['mean'], '.4f')}"
        f" | {_fmt(cp['art_abs_offset_mps']['mean'])} |",
        *(
            [
                f"| ART closed rollout (before its safety repair) | {_fmt(cp['art_closed_relative_offset']['median'], '.4f')} | "  # noqa: E501
                f"{_fmt(cp['art_closed_relative_offset']['mean'], '.4f')} | {_fmt(cp['art_closed_abs_offset_mps']['mean'])} |"  # noqa: E501
            ]
            if cp.get("n_closed")
            else []
        ),
        f"| ART raw rollout (before closing) | {_fmt(cp['art_raw_relative_offset']['median'], '.4f')} | "
        f"{_fmt(cp['art_raw_relative_offset']['mean'], '.4f')} | {_fmt(cp['art_raw_abs_offset_mps']['mean'])} |",
        f"| CVX | {_fmt(cp['cvx_relative_offset']['median'], '.4f')} | {_fmt(cp['cvx_relative_offset']['mean'], '.4f')}"
        f" | {_fmt(cp['cvx_abs_offset_mps']['mean'])} |",
        "",
        f"ART closer to J* than CVX in {_pct(cp['fraction_art_closer'])} of the scenarios "
        f"(mean gain {_fmt(cp['mean_improvement_mps'])} m/s); the raw rollout's Δv in "
        f"{_pct(cp['fraction_art_raw_closer'])} (mean gain {_fmt(cp['mean_improvement_raw_mps'])} m/s).",
    ]


def _check_lines(ch: dict[str, Any]) -> list[str]:
    """One paragraph per check that ran (Monte Carlo, nonlinear flight); none if neither did."""
    lines: list[str] = []
    for key, what in (
        ("monte_carlo", "Monte Carlo of the model's Σ"),
        ("monte_carlo_sources", "Monte Carlo of the uncertainty sources, flown"),
    ):
        if key not in ch:
            continue
        m = ch[key]
        lines += [
            "",
            f"{what} ({m['k']} converged ART-SCP trajectories, {m['n_samples']} samples per maneuver): "
            f"max per-(maneuver, epoch) entry rate median {_fmt(m['max_per_epoch']['median'], '.5f')}, worst "
            f"{_fmt(m['max_per_epoch']['max'], '.5f')} vs Δ = {m['delta']:g} (s.e. {m['stderr_delta']:.1e}); "
            f"{m['trajectories_with_max_le_delta']}/{m['k']} trajectories at or below Δ, "
            f"{m['trajectories_with_max_le_delta_3se']}/{m['k']} within Δ + 3 s.e.; "
            f"{m['cells_over_delta']} of {m['cells']} cells above Δ, "
            f"{m.get('cells_over_delta_3se', 0)} above Δ + 3 s.e.",
        ]
    if "nonlinear" in ch:
        n = ch["nonlinear"]
        lines += [
            "",
            f"Nonlinear two-body + J2 flight ({n['k']} converged ART-SCP trajectories): terminal miss median "
            f"{_fmt(n['terminal_miss_m']['median'], '.1f')} m (max {_fmt(n['terminal_miss_m']['max'], '.1f')} m; "
            f"median {_pct(n['relative_miss']['median'])} of the initial separation); keep-out entries: "
            f"controlled {n['controlled_enters_koz']}, drift {n['drift_enters_koz']}; drifts entering the "
            f"active sphere: {n['drift_enters_active']}; min drift margin {n['min_drift_margin_m']:.0f} m.",
        ]
        if "nonlinear_open" in ch:
            o = ch["nonlinear_open"]
            lines[-1] += (
                f" After the osculating closure ({n.get('closed', 0)} of {n['k']} re-solved on their flown "
                f"offsets); before it: terminal miss median {_fmt(o['terminal_miss_m']['median'], '.1f')} m "
                f"(max {_fmt(o['terminal_miss_m']['max'], '.1f')} m), drifts entering the active sphere "
                f"{o['drift_enters_active']}, min drift margin {o['min_drift_margin_m']:.0f} m."
            )
    return lines


def _target_table(targets: list[dict[str, Any]]) -> list[str]:
    """The targets table: name (threshold), measured value, met."""
    lines = ["", "| target | measured | met |", "|---|---|:---:|"]
    for t in targets:
        lines.append(
            f"| {t['name']} ({t['threshold']}) | {_measured(t['measured'])} | {'yes' if t['met'] else 'no'} |"
        )
    return lines


def _measured(value: Any) -> str:
    """A target's measured value for the table: per-bin success pairs as 'bin: ART/CVX %', numbers rounded."""
    if isinstance(value, dict):
        return (
            "; ".join(f"{k}: {_pct(a)} / {_pct(c)}" for k, (a, c) in value.items())
            + " (ART-SCP / CVX-SCP)"
        )
    if isinstance(value, (list, tuple)):
        return " vs ".join(_fmt(v) for v in value)
    if isinstance(value, float):
        return f"{value:.3f}"
    return json.dumps(value)
