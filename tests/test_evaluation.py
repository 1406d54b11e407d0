"""tradespace evaluate: end to end, resume, refusals, c1 bins, debris sampling, nonlinear flight."""

import json
from pathlib import Path

import numpy as np
import pytest
from evaluation_args import SMALL

from tradespace import flight, scenarios
from tradespace.cli import main
from tradespace.evaluation import markdown, sources, summary

CATALOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog" / "odap_3le_2022.txt"


def test_cli_end_to_end_writes_results(leo_run):
    doc = json.loads((leo_run / "results.json").read_text())
    s = doc["summary"]
    for key in ("art_scp", "cvx_scp", "bins", "cost_prediction", "runtime", "targets", "checks"):
        assert key in s
    assert s["scenarios"] == 6 and s["seed"] == 1000 and doc["manifest"]["experiment"] == "leo"
    for m in ("art_scp", "cvx_scp"):
        assert {"success_rate", "median_cost", "median_cost_both", "median_iterations"} <= set(s[m])
    assert sum(b["n"] for b in s["bins"]) == s["evaluated"]
    assert all({"name", "measured", "met"} <= set(t) for t in s["targets"])
    assert s["checks"]["nonlinear"]["k"] == 1 and s["checks"]["monte_carlo"]["k"] == 1
    # the flight after the osculating closure, and the same flight before it
    assert s["checks"]["nonlinear_open"]["k"] == 1 and s["checks"]["nonlinear"]["closed"] in (0, 1)
    assert s["checks"]["monte_carlo_sources"]["k"] == 1 and s["fidelity"] == "mean-j2"
    (check,) = [json.loads(f.read_text()) for f in (leo_run / "checks").glob("*.json")]
    assert check["monte_carlo"]["n_samples"] == check["monte_carlo_sources"]["n_samples"] == 2000
    for name in (
        "success_rate.png",
        "delta_j.png",
        "iterations.png",
        "cost_prediction.png",
        "runtime.png",
        "report.html",
    ):
        assert (leo_run / name).stat().st_size > 0
    md = markdown.results_markdown(s)
    assert "| CVX c1 |" in md and "ART closer to J*" in md


def test_a_record_keeps_where_its_refinement_stopped_for_the_closure(leo_run):
    """A converged ART-SCP record keeps its SCvx* state (strict JSON), so the nonlinear check's
    closure continues that run as `pareto`'s does, instead of starting SCvx* over."""
    from tradespace.optimize.scp import SCvxState

    recs = json.loads((leo_run / "chunks" / "000000-000006.json").read_text())
    recs = recs["records"] if isinstance(recs, dict) else recs
    conv = [r for r in recs if r.get("status") == "ok" and r["art_scp"]["converged"]]
    assert conv
    for r in conv:
        state = SCvxState.from_dict(r["art_scp"]["scvx_state"])
        assert state.w >= 10.0 and state.s_u > 0 and np.all(state.mu >= 0)
        n = len(r["art_scp"]["controls_mps"])
        assert len(state.mu) in (
            n - 1,
            n,
        )  # one multiplier per constrained maneuver (the last one's unless relaxed)
        assert (
            json.loads(json.dumps(state.to_dict(), allow_nan=False)) == r["art_scp"]["scvx_state"]
        )


def test_resume_solves_only_missing_chunks(leo_run, capsys):
    first = leo_run / "chunks" / "000000-000006.json"
    before = (first.stat().st_mtime_ns, first.read_bytes())
    capsys.readouterr()
    rc = main(
        [
            "evaluate",
            "--experiment",
            "leo",
            "--count",
            "10",
            "--out",
            str(leo_run),
            "--json",
            *SMALL,
        ]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["scenarios"] == 10
    assert (first.stat().st_mtime_ns, first.read_bytes()) == before
    assert sorted(p.name for p in (leo_run / "chunks").glob("*.json")) == [
        "000000-000006.json",
        "000006-000010.json",
    ]
    assert [
        r["index"]
        for r in json.loads((leo_run / "chunks" / "000006-000010.json").read_text())["records"]
    ] == [6, 7, 8, 9]


def test_manifest_mismatch_is_refused(leo_run, capsys):
    rc = main(
        [
            "evaluate",
            "--experiment",
            "leo",
            "--count",
            "6",
            "--seed",
            "1001",
            "--out",
            str(leo_run),
            *SMALL,
        ]
    )
    err = capsys.readouterr().err
    assert (
        rc == 2
        and "another evaluation" in err
        and "seed" in err
        and len(err.strip().splitlines()) == 1
    )


def test_training_seed_and_missing_catalog_are_refused(tmp_path, capsys):
    for args, needle in (
        (["--experiment", "leo", "--seed", "0"], "training seed"),
        (["--experiment", "debris"], "--catalog"),
    ):
        rc = main(["evaluate", *args, "--out", str(tmp_path / "x"), "--quiet"])
        err = capsys.readouterr().err
        assert (
            rc == 2
            and needle in err
            and len(err.strip().splitlines()) == 1
            and "Traceback" not in err
        )
    assert not (tmp_path / "x").exists()


def test_the_seeds_of_a_fine_tunes_start_are_training_seeds_too(tmp_path, capsys):
    """The shipped elliptic model is a fine-tune on seed 1 of a model trained on seed 0: test
    scenarios of either seed overlap its training data and are refused; a recorded
    ``training_seeds`` list (what train writes) is honoured as well."""
    from tradespace.model.checkpoint import load, shipped

    ckpt = load(shipped("elliptic"))
    assert ckpt.meta["data"]["seed"] == 1 and set(ckpt.training_seeds) == {0, 1}
    for seed in ("0", "1"):
        rc = main(
            [
                "evaluate",
                "--experiment",
                "elliptic",
                "--seed",
                seed,
                "--out",
                str(tmp_path / "x"),
                "--quiet",
            ]
        )
        err = capsys.readouterr().err
        assert (
            rc == 2
            and "training seed" in err
            and "0, 1" in err
            and len(err.strip().splitlines()) == 1
        )
    ckpt.meta["training_seeds"] = [7]
    assert ckpt.training_seeds == (0, 1, 7)


def _rec(c1, art, cvx, cvx_cost=1.0):
    """A hand-made record: (converged, cost, iterations) per SCP method."""

    def m(c):
        return {
            "converged": c[0],
            "cost": c[1],
            "iterations": c[2],
            "runtime_s": 0.1,
            "c1": 0,  # noqa: E731
            "status": "converged" if c[0] else "iteration_limit",
        }

    return {
        "index": 0,
        "status": "ok",
        "cvx": {"cost": cvx_cost, "c1": c1, "runtime_s": 0.01},
        "art": {"cost": 1.2, "c1": 1, "runtime_s": 0.01},
        "art_scp": m(art),
        "cvx_scp": m(cvx),
    }


def test_bins_on_hand_made_records():
    recs = [
        _rec(0, (True, 1.0, 2), (True, 1.0, 1)),
        _rec(2, (True, 1.5, 10), (False, None, 50)),
        _rec(1, (True, 1.3, 6), (True, 1.4, 8)),
        _rec(7, (False, None, 50), (True, 2.0, 30)),
        _rec(25, (True, 3.0, 20), (True, 4.0, 40), cvx_cost=2.0),
    ]
    bins = summary.bin_records(recs)
    assert [b["label"] for b in bins] == ["0", "1-2", "3-5", "6-10", "11-20", ">20"]
    assert [b["n"] for b in bins] == [1, 2, 0, 1, 0, 1]
    b12 = bins[1]
    assert b12["art_scp"]["success_rate"] == 1.0 and b12["cvx_scp"]["success_rate"] == 0.5
    assert b12["art_scp"]["median_delta_j"] == pytest.approx(0.4) and b12["cvx_scp"][
        "median_delta_j"
    ] == pytest.approx(0.4)
    assert b12["art_scp"]["median_iterations"] == 8 and b12["cvx_scp"]["median_iterations"] == 8
    assert (
        bins[3]["art_scp"]["success_rate"] == 0.0 and bins[3]["art_scp"]["median_delta_j"] is None
    )
    assert bins[2]["art_scp"]["success_rate"] is None
    s = summary.summarize(recs, "elliptic")
    assert s["both_converged"] == 3  # records 0, 2 and 4
    assert s["art_scp"]["median_cost_both"] == pytest.approx(1.3) and s["cvx_scp"][
        "median_cost_both"
    ] == pytest.approx(1.4)
    assert s["art_scp"]["success_rate"] == pytest.approx(0.8) and s["cvx_scp"][
        "success_rate"
    ] == pytest.approx(0.8)
    cp = s["cost_prediction"]  # J* = 1.0, 1.5, 1.3, 2.0, 3.0; J_CVX = 1, 1, 1, 1, 2; J_ART = 1.2
    assert cp["n"] == 5 and cp["fraction_art_closer"] == pytest.approx(
        0.6
    )  # |ΔART| < |ΔCVX| in records 1, 2, 3
    assert cp["cvx_relative_offset"]["median"] == pytest.approx(-1 / 3)
    assert (
        cp["n_closed"] == 0 and cp["art_closed_abs_offset_mps"]["mean"] is None
    )  # records without it
    for r in recs:
        r["art"]["closed_cost"] = (
            1.1  # the closed rollout's Δv before the repair (J_ART = 1.2 after)
        )
    closed = summary.summarize(recs, "elliptic")["cost_prediction"]
    assert closed["n_closed"] == 5
    assert closed["art_closed_abs_offset_mps"]["mean"] == pytest.approx(
        np.mean(np.abs(1.1 - np.array([1.0, 1.5, 1.3, 2.0, 3.0])))
    )
    assert (
        closed["art_abs_offset_mps"] == cp["art_abs_offset_mps"]
    )  # the delivered one is still the repaired
    gain = next(t for t in s["targets"] if "+ 5 points" in t["name"])
    assert gain["measured"] == pytest.approx(0.0) and gain["met"] is False


@pytest.mark.skipif(not CATALOG.exists(), reason="shared catalog snapshot not available")
def test_debris_sampling_flattens_the_density():
    from tradespace.mission.catalog import filter_entries, read_catalog

    entries = filter_entries(
        read_catalog(CATALOG).entries,
        a_range_m=sources.DEBRIS_A_RANGE_M,
        e_range=sources.DEBRIS_E_RANGE,
    )
    targets = sources.sample_debris(entries, seed=1000)
    assert len(targets) == sources.DEBRIS_TARGETS == len({t.norad_id for t in targets})
    assert targets == sources.sample_debris(entries, seed=1000)
    n_cells = sources.DEBRIS_GRID[0] * sources.DEBRIS_GRID[1]
    raw = sources.debris_cells(
        np.array([float(x.elements.a) for x in entries]),
        np.array([float(x.elements.e) for x in entries]),
    )
    got = sources.debris_cells(
        np.array([float(t.elements.a) for t in targets]),
        np.array([float(t.elements.e) for t in targets]),
    )
    assert sources.normalized_entropy(got, n_cells) > sources.normalized_entropy(raw, n_cells) + 0.1
    share = lambda c: np.bincount(c, minlength=n_cells).max() / len(c)  # noqa: E731
    assert share(got) < 0.6 * share(raw)  # measured 3.4 % against 6.5 % (entropy 0.95 against 0.80)
    e_raw = np.array([float(x.elements.e) for x in entries])
    e_got = np.array([float(t.elements.e) for t in targets])
    assert np.mean(e_got > 0.05) > 2 * np.mean(e_raw > 0.05)  # the eccentric tail is oversampled


def test_debris_builder_reproduces_the_elliptic_sampler():
    for index in range(5):
        ref = scenarios.sample("elliptic", seed=1000, index=index)
        assert scenarios.elliptic_problem(1000, index, chief=ref.chief).to_json() == ref.to_json()
    chief = scenarios.sample("elliptic", seed=5, index=3).chief
    target = sources.DebrisTarget(1, "X", chief)
    src = sources.ScenarioSource("debris", 1000, (target,))
    p = src.problem(4)
    ref = scenarios.sample("elliptic", seed=1000, index=4)
    assert p.chief == chief and p.n_steps == ref.n_steps
    np.testing.assert_allclose(
        p.dynamics().psi[-1] @ p.xf, scenarios.ELLIPTIC_TERMINAL_RTN, atol=1e-6
    )


def test_nonlinear_flight_of_a_converged_trajectory_lands_near_the_waypoint():
    from tradespace.optimize import solve_cvx, solve_scp
    from tradespace.optimize.model import Model

    p = scenarios.sample("leo", seed=1000, index=0)
    model = Model.build(p, "linear")
    lin, safety = model.lin, model.safety
    sol = solve_scp(model, initial=solve_cvx(p, lin))
    assert sol.converged
    flown = flight.fly_impulses(p, lin, sol.controls, safety)
    free = flight.fly_impulses(p, lin, np.zeros_like(sol.controls), safety)
    assert flown.initial_separation_m > 10e3
    assert flown.relative_miss < 0.01  # measured 0.4 % (linearization: separation²/a ≈ 40 m)
    assert flown.terminal_miss_m < 0.005 * free.terminal_miss_m  # the impulses do the work
    assert not flown.controlled_enters_koz


def test_osculating_start_of_a_near_circular_chief_reproduces_its_means():
    """The fixed point works in nonsingular elements: e = 1e-3 must not be driven below zero."""
    from tradespace import roe
    from tradespace.flight import averaging_window, integrate_pair, one_orbit_means
    from tradespace.orbits import OrbitalElements, elements_to_rv

    chief = OrbitalElements(7000e3, 1e-3, 1.0, 0.3, 0.2, 0.1)
    p = scenarios.elliptic_problem(1000, 5, chief=chief)
    c_osc, x_osc = flight.osculating_start(p.chief, p.x0, p.kind)
    period = averaging_window(chief, "keplerian")
    r_c, v_c = elements_to_rv(c_osc)
    r_d, v_d = elements_to_rv(roe.to_elements(c_osc, x_osc, p.kind))
    c_mean, x_mean = one_orbit_means(
        integrate_pair(r_c, v_c, r_d, v_d, -1.05 * period, 1.05 * period),
        [0.0],
        period,
        p.kind,
        passes=2,
    )
    assert abs(float(c_mean[0].a) - chief.a) < 0.05  # m
    assert abs(float(c_mean[0].e) - chief.e) < 1e-8
    assert np.max(np.abs(x_mean[0] * chief.a - p.x0)) < 0.1  # m, at 190 km (two fixed-point steps)


def test_a_resume_with_other_monte_carlo_samples_redoes_that_check():
    """A check record counts as done only at the requested --mc-samples (both Monte Carlo checks),
    so a resumed run never mixes sample sizes."""
    from tradespace.evaluation.runner import _has_monte_carlo

    done = {"monte_carlo": {"n_samples": 2000}, "monte_carlo_sources": {"n_samples": 2000}}
    assert _has_monte_carlo(done, 2000)
    assert not _has_monte_carlo(done, 20000)
    assert not _has_monte_carlo({"monte_carlo": {"n_samples": 2000}}, 2000)
    assert not _has_monte_carlo({"index": 3}, 2000)
