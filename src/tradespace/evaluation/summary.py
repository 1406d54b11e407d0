"""The evaluation's summary: c₁ bins, success rates, ΔJ, cost prediction, checks, targets.

Summary (:func:`summarize`): c₁ bins ``C1_BINS`` of the CVX solution; per bin and overall the SCP
success rate (converged / scenarios whose CVX solved), median ΔJ = J_SCP − J_CVX and iterations
over converged runs. Median cost is reported on the scenarios where BOTH methods converged (the
comparison) and over each method's own converged set. Cost prediction: J* = lowest converged SCP
cost of the scenario; relative offsets (J − J*)/J* of ART and CVX. Costs are Δv in m/s.

Pure functions of the records (:func:`tradespace.evaluation.tasks.evaluate_scenarios`) and check
results (:func:`tradespace.evaluation.tasks.run_check`); everything returned is JSON-able.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tradespace.evaluation.sources import SCENARIO_OF

C1_BINS: tuple[tuple[int, int | None], ...] = (
    (0, 0),
    (1, 2),
    (3, 5),
    (6, 10),
    (11, 20),
    (21, None),
)
"""CVX c₁ bins, inclusive; None: no upper bound."""
MIN_BIN_SAMPLES = 30  # a bin's success rates enter the targets only from this many scenarios


def bin_label(lo: int, hi: int | None) -> str:
    """A bin's name: "0", "1-2", ">20"."""
    return f">{lo - 1}" if hi is None else (str(lo) if lo == hi else f"{lo}-{hi}")


def bin_of(c1: int, bins: tuple[tuple[int, int | None], ...] = C1_BINS) -> int:
    """Index of the bin holding c₁."""
    for j, (lo, hi) in enumerate(bins):
        if c1 >= lo and (hi is None or c1 <= hi):
            return j
    raise ValueError(f"c1 = {c1} is in no bin")


def _values(records: list[dict], method: str, key: str) -> np.ndarray:
    """``record[method][key]`` of every record as floats ``(n,)``, NaN where None."""
    return np.array(
        [np.nan if r[method][key] is None else float(r[method][key]) for r in records], dtype=float
    )


def _median(x: np.ndarray) -> float | None:
    """Median of the finite entries, None if there are none."""
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def _stats(x: np.ndarray) -> dict[str, float | None]:
    """n, median, mean, p10, p90, min, max of the finite entries of ``x`` (None when there are none)."""
    x = x[np.isfinite(x)]
    if not x.size:
        return {
            "n": 0,
            "median": None,
            "mean": None,
            "p10": None,
            "p90": None,
            "min": None,
            "max": None,
        }
    return {
        "n": int(x.size),
        "median": float(np.median(x)),
        "mean": float(np.mean(x)),
        "p10": float(np.percentile(x, 10)),
        "p90": float(np.percentile(x, 90)),
        "min": float(x.min()),
        "max": float(x.max()),
    }


def _method_stats(records: list[dict], method: str) -> dict[str, Any]:
    """Success rate, ΔJ and iterations of one SCP method over ``records`` (all with CVX solved);
    ``n_restarted``: how many converged from their second start (pipeline.refine; a record written
    before the restart existed has none)."""
    conv = np.array([r[method]["converged"] for r in records], dtype=bool)
    dj = _values(records, method, "cost") - _values(records, "cvx", "cost")
    it = _values(records, method, "iterations")
    return {
        "n": len(records),
        "n_converged": int(conv.sum()),
        "n_restarted": sum(bool(r[method].get("restarted")) for r in records),
        "success_rate": float(conv.mean()) if records else None,
        "median_delta_j": _median(dj[conv]),
        "median_iterations": _median(it[conv]),
    }


def bin_records(
    records: list[dict], bins: tuple[tuple[int, int | None], ...] = C1_BINS
) -> list[dict[str, Any]]:
    """Per CVX-c₁ bin: n and, for each SCP method, success rate, median ΔJ (m/s) and iterations
    over its converged runs. ``records``: the "ok" records (CVX solved); one whose CVX c₁ is unknown
    (its trajectory outside the exact model's domain) is in no bin (counted in the summary)."""
    groups: list[list[dict]] = [[] for _ in bins]
    for r in records:
        if r["cvx"]["c1"] is not None:
            groups[bin_of(int(r["cvx"]["c1"]), bins)].append(r)
    return [
        {
            "label": bin_label(lo, hi),
            "lo": lo,
            "hi": hi,
            "n": len(g),
            "art_scp": _method_stats(g, "art_scp"),
            "cvx_scp": _method_stats(g, "cvx_scp"),
        }
        for (lo, hi), g in zip(bins, groups)
    ]


def cost_prediction(records: list[dict]) -> dict[str, Any]:
    """ART and CVX as predictors of J* (lowest converged SCP cost): relative offsets (J − J*)/J*,
    absolute offsets (m/s) and the fraction of scenarios where ART is strictly closer to J*.

    Three ART costs: ``art`` is the delivered trajectory's (after the rollout's terminal closing
    and its safety repair, :mod:`tradespace.optimize.repair`); ``art_closed`` the closed
    rollout's, before the repair; ``art_raw`` the raw rollout's own Δv, before closing (the
    paper's "ART-inferred control cost"). The last two are left out of records written before
    they were recorded.
    """
    j_art, j_cvx = _values(records, "art", "cost"), _values(records, "cvx", "cost")
    j_raw, j_closed = (
        np.array([np.nan if r["art"].get(key) is None else float(r["art"][key]) for r in records])
        for key in ("raw_cost", "closed_cost")
    )
    scp = (
        np.stack(
            [
                np.where([r[m]["converged"] for r in records], _values(records, m, "cost"), np.nan)
                for m in ("art_scp", "cvx_scp")
            ]
        )
        if records
        else np.zeros((2, 0))
    )
    has = np.any(np.isfinite(scp), axis=0)
    j_star = np.where(has, np.nanmin(np.where(np.isfinite(scp), scp, np.inf), axis=0), np.nan)
    ok = has & (j_star > 0) & np.isfinite(j_art)
    d_art, d_cvx = (j_art - j_star)[ok], (j_cvx - j_star)[ok]
    out = {
        "n": int(ok.sum()),
        "art_relative_offset": _stats(d_art / j_star[ok]),
        "cvx_relative_offset": _stats(d_cvx / j_star[ok]),
        "art_abs_offset_mps": _stats(np.abs(d_art)),
        "cvx_abs_offset_mps": _stats(np.abs(d_cvx)),
        "fraction_art_closer": float(np.mean(np.abs(d_art) < np.abs(d_cvx))) if ok.any() else None,
        "mean_improvement_mps": float(np.mean(np.abs(d_cvx) - np.abs(d_art))) if ok.any() else None,
    }
    raw = ok & np.isfinite(j_raw)
    d_raw, d_cvx_r = (j_raw - j_star)[raw], (j_cvx - j_star)[raw]
    out.update(
        {
            "n_raw": int(raw.sum()),
            "art_raw_relative_offset": _stats(d_raw / j_star[raw]),
            "art_raw_abs_offset_mps": _stats(np.abs(d_raw)),
            "fraction_art_raw_closer": float(np.mean(np.abs(d_raw) < np.abs(d_cvx_r)))
            if raw.any()
            else None,
            "mean_improvement_raw_mps": float(np.mean(np.abs(d_cvx_r) - np.abs(d_raw)))
            if raw.any()
            else None,
        }
    )
    closed = ok & np.isfinite(j_closed)
    d_closed = (j_closed - j_star)[closed]
    out.update(
        {
            "n_closed": int(closed.sum()),
            "art_closed_relative_offset": _stats(d_closed / j_star[closed]),
            "art_closed_abs_offset_mps": _stats(np.abs(d_closed)),
        }
    )
    return out


def _check_summary(checks: list[dict]) -> dict[str, Any]:
    """Monte Carlo and nonlinear checks aggregated over the checked scenarios, plus the errors of
    nonlinear checks that could not run."""
    nl = [c["nonlinear"] for c in checks if "nonlinear" in c]
    out: dict[str, Any] = {
        "nonlinear_errors": [
            f"{c['index']}: {c['nonlinear_error']}" for c in checks if "nonlinear_error" in c
        ]
    }
    for key in ("monte_carlo", "monte_carlo_sources"):  # the model's Σ sampled; the sources sampled
        mc = [c[key] for c in checks if key in c]
        if not mc:
            continue
        mx = np.array([m["max_per_epoch"] for m in mc])
        out[key] = {
            "k": len(mc),
            "n_samples": mc[0]["n_samples"],
            "delta": mc[0]["delta"],
            "stderr_delta": mc[0]["stderr_delta"],
            "max_per_epoch": _stats(mx),
            "trajectories_with_max_le_delta": int(np.sum(mx <= mc[0]["delta"])),
            "trajectories_with_max_le_delta_3se": int(
                np.sum(mx <= mc[0]["delta"] + 3 * mc[0]["stderr_delta"])
            ),
            "cells_over_delta": int(sum(m["cells_over_delta"] for m in mc)),
            "cells_over_delta_3se": int(sum(m.get("cells_over_delta_3se", 0) for m in mc)),
            "cells": int(sum(m["cells"] for m in mc)),
            "max_per_step": _stats(np.array([m["max_per_step"] for m in mc])),
        }
    if nl:  # after the osculating closure; "nonlinear_open": the same flights before it
        out["nonlinear"] = _flight_stats(nl)
        out["nonlinear"]["closed"] = int(
            sum(c.get("closure_rounds", 0) > 0 for c in checks if "nonlinear" in c)
        )
        opened = [c["nonlinear_open"] for c in checks if "nonlinear_open" in c]
        if opened:
            out["nonlinear_open"] = _flight_stats(opened)
    return out


def _flight_stats(nl: list[dict]) -> dict[str, Any]:
    """Statistics of osculating flights (:class:`tradespace.flight.NonlinearCheck` dicts)."""
    get = lambda key: np.array([float(x[key]) for x in nl])  # noqa: E731
    return {
        "k": len(nl),
        "terminal_miss_m": _stats(get("terminal_miss_m")),
        "relative_miss": _stats(get("relative_miss")),
        "terminal_velocity_miss_mps": _stats(get("terminal_velocity_miss_mps")),
        "min_controlled_range_m": float(get("min_controlled_range_m").min()),
        "min_drift_margin_m": float(get("min_drift_margin_m").min()),
        "controlled_enters_koz": int(sum(x["controlled_enters_koz"] for x in nl)),
        "drift_enters_koz": int(sum(x["drift_enters_koz"] for x in nl)),
        "drift_enters_active": int(sum(x["drift_enters_active"] for x in nl)),
    }


def _target(name: str, threshold: str, measured: Any, met: bool) -> dict[str, Any]:
    """One target's JSON-able entry."""
    return {"name": name, "threshold": threshold, "measured": measured, "met": bool(met)}


def targets(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """The targets to report, each with its measured value and whether it is met (never forced)."""
    art, cvx = summary["art_scp"], summary["cvx_scp"]
    big = [b for b in summary["bins"] if b["n"] >= MIN_BIN_SAMPLES]
    per_bin = {
        b["label"]: [b["art_scp"]["success_rate"], b["cvx_scp"]["success_rate"]] for b in big
    }
    out = [
        _target(
            f"ART-SCP success >= CVX-SCP in every c1 bin with >= {MIN_BIN_SAMPLES} scenarios",
            "art >= cvx per bin (needs at least one such bin)",
            per_bin,
            bool(big) and all(a >= c for a, c in per_bin.values()),
        )
    ]
    if art["success_rate"] is not None:
        gain = 100.0 * (art["success_rate"] - cvx["success_rate"])
        out.append(
            _target(
                "ART-SCP success rate >= CVX-SCP + 5 points overall",
                ">= 5 points",
                round(gain, 3),
                gain >= 5.0,
            )
        )
    a_c, c_c = art["median_cost_both"], cvx["median_cost_both"]
    out.append(
        _target(
            "median ART-SCP cost <= CVX-SCP (scenarios where both converged), m/s",
            "art <= cvx",
            [a_c, c_c],
            a_c is not None and c_c is not None and a_c <= c_c,
        )
    )
    a_i, c_i = art["median_iterations_both"], cvx["median_iterations_both"]
    out.append(
        _target(
            "median ART-SCP iterations <= CVX-SCP (both converged)",
            "art <= cvx",
            [a_i, c_i],
            a_i is not None and c_i is not None and a_i <= c_i,
        )
    )
    note = (
        ""
        if SCENARIO_OF[summary["experiment"]] == "elliptic"
        else " (stated for the elliptic scenarios)"
    )
    for key, what in (
        ("fraction_art_raw_closer", "raw rollout Δv (the paper's ART cost)"),
        ("fraction_art_closer", "delivered trajectory's Δv (closed and repaired)"),
    ):
        frac = summary["cost_prediction"].get(key)
        out.append(
            _target(
                f"ART closer to J* than CVX, {what}{note}",
                ">= 0.70",
                frac,
                frac is not None and frac >= 0.70,
            )
        )
    return out


def summarize(
    records: list[dict],
    experiment: str,
    checks: list[dict] | None = None,
    meta: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The experiment's summary (JSON-able; see the module docstring and docs/results.md)."""
    ok = [r for r in records if r["status"] == "ok"]
    both = [r for r in ok if r["art_scp"]["converged"] and r["cvx_scp"]["converged"]]
    summary: dict[str, Any] = {
        "experiment": experiment,
        **(meta or {}),
        "scenarios": len(records),
        "evaluated": len(ok),
        "cvx_failed": sum(r["status"] == "cvx_failed" for r in records),
        "failed": sum(r["status"].startswith("failed") for r in records),
        "both_converged": len(both),
        "cvx_c1_unknown": sum(r["cvx"]["c1"] is None for r in ok),
    }
    for m in ("art_scp", "cvx_scp"):
        st = _method_stats(ok, m)
        conv = [r for r in ok if r[m]["converged"]]
        st["median_cost"] = _median(_values(conv, m, "cost")) if conv else None
        st["median_cost_both"] = _median(_values(both, m, "cost")) if both else None
        st["median_delta_j_both"] = (
            _median(_values(both, m, "cost") - _values(both, "cvx", "cost")) if both else None
        )
        st["median_iterations_both"] = _median(_values(both, m, "iterations")) if both else None
        summary[m] = st
    summary["bins"] = bin_records(ok)
    summary["cost_prediction"] = cost_prediction(ok)
    summary["runtime"] = {
        m: _stats(_values(ok, m, "runtime_s")) if ok else _stats(np.array([]))
        for m in ("cvx", "art", "cvx_scp", "art_scp")
    }
    summary["checks"] = _check_summary(checks or [])
    summary["targets"] = targets(summary)
    return summary
