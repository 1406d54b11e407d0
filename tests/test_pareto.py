"""Trade study (tradespace pareto): problem construction, the four methods, outputs, CLI refusals."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from tradespace import scenarios  # noqa: E402
from tradespace.cli import main  # noqa: E402
from tradespace.errors import InputError  # noqa: E402
from tradespace.meanj2 import MeanJ2Dynamics  # noqa: E402
from tradespace.mission import pareto  # noqa: E402
from tradespace.model.checkpoint import load, shipped  # noqa: E402
from tradespace.optimize.repair import MISS_TOL  # noqa: E402
from tradespace.orbits import OrbitalElements  # noqa: E402

CATALOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog" / "odap_3le_2022.txt"


def test_representative_flight_times_are_the_trained_horizons():
    spec = pareto.representative()
    assert list(spec.horizons()) == [
        35,
        38,
        41,
        44,
        47,
        50,
    ]  # t_f = (N−1)·Δt: 4.16 h ↔ 35, 6.0 h ↔ 50
    problems = spec.problems()
    for p in problems:
        lin = p.dynamics()
        np.testing.assert_allclose(lin.psi[-1] @ p.xf, scenarios.ELLIPTIC_TERMINAL_RTN, atol=1e-6)
        np.testing.assert_array_equal(p.x0, scenarios.REPRESENTATIVE.x0)
    assert pareto.validate(spec, load(shipped("elliptic"))) == []
    # merged horizons: more requested flight times than steps in the range
    assert (
        len(
            pareto.TradeSpec(spec.chief, spec.x0, spec.xf_rtn, 5 * 3600, 5.05 * 3600, 10).horizons()
        )
        == 1
    )


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(tof_min_s=7200, tof_max_s=3600), "shorter"),
        (dict(count=0), "integer"),
        (dict(x0=np.full(6, np.nan)), "finite"),
    ],
)
def test_trade_spec_rejects_bad_requests(kw, match):
    base = dict(
        chief=scenarios.REPRESENTATIVE.chief,
        x0=scenarios.REPRESENTATIVE.x0,
        xf_rtn=scenarios.ELLIPTIC_TERMINAL_RTN,
        tof_min_s=4 * 3600,
        tof_max_s=5 * 3600,
        count=3,
    )
    with pytest.raises(ValueError, match=match):
        pareto.TradeSpec(**{**base, **kw})


def test_trained_range_issues_name_the_bound():
    spec = pareto.representative()
    far = pareto.TradeSpec(
        scenarios.REPRESENTATIVE.chief.__class__(20000e3, 0.5, 1.0, 0, 0, 0),
        spec.x0,
        spec.xf_rtn,
        3600,
        2 * 3600,
        2,
    )
    ckpt = load(shipped("elliptic"))
    issues = " ".join(pareto.validate(far, ckpt, force=True))
    assert "6500 .. 11000" in issues and "0.001 .. 0.35" in issues and "flight time" in issues
    with pytest.raises(InputError, match="--force"):
        pareto.validate(far, ckpt)


def test_a_start_state_the_linear_models_cannot_represent_is_warned():
    """The paper's start is a small offset from its e = 0.195 target (no warning); on a near-circular
    target the same a·eROE need the servicer's mean anomaly radians away, and the study says so."""
    spec = pareto.representative()
    ckpt = load(shipped("elliptic"))
    assert pareto.start_issue(spec.chief, spec.x0) is None and pareto.validate(spec, ckpt) == []
    chief = spec.chief.__class__(
        9500e3, 0.002, spec.chief.i, spec.chief.raan, spec.chief.argp, spec.chief.M
    )
    near = pareto.TradeSpec(chief, spec.x0, spec.xf_rtn, spec.tof_min_s, spec.tof_max_s, 2)
    issues = pareto.validate(near, ckpt)
    assert len(issues) == 1 and "mean anomaly" in issues[0] and "unreliable" in issues[0]


@pytest.fixture(scope="module")
def study():
    spec = pareto.representative(count=3)
    return pareto.run(spec, load(shipped("elliptic")), refine=True, workers=2)


def test_run_gives_all_four_methods_with_consistent_costs(study):
    assert [p.n_steps for p in study.points] == [35, 42, 50]  # 5.08 h rounds to 41.5 steps → 42
    for p, prob, lin in zip(study.points, study.problems, study.lins):
        assert p.cvx.status == "optimal" and p.art is not None
        # CVX is the relaxation's optimum: no safe trajectory and no ART rollout beats it
        exact = MeanJ2Dynamics(lin)
        for m in (p.art, p.art_scp, p.cvx_scp):
            assert m.cost >= p.cvx.cost * (1 - 1e-6)
        # every returned trajectory obeys the exact secular-J2 dynamics (fidelity mean-j2) and reaches
        # the waypoint: the refinements to 1 cm, ART's repaired rollout within the repair's MISS_TOL
        # (its LTV closing, flown there, missed by hundreds of metres)
        np.testing.assert_allclose(
            p.art.states, exact.propagate(prob.x0, p.art.controls), atol=1e-3
        )
        np.testing.assert_allclose(
            exact.impulse(prob.n_steps - 1, p.art.states[-1], p.art.controls[-1]),
            prob.xf,
            atol=MISS_TOL,
        )
        for m in (p.art_scp, p.cvx_scp):
            np.testing.assert_allclose(m.states, exact.propagate(prob.x0, m.controls), atol=1e-3)
            np.testing.assert_allclose(
                exact.impulse(prob.n_steps - 1, m.states[-1], m.controls[-1]), prob.xf, atol=1e-2
            )
        for m in (p.art_scp, p.cvx_scp):
            assert m.converged and m.c1 == 0 and m.iterations >= 1
        assert p.cvx.c1 > 0  # the relaxation ignores safety: this is why SCP is needed
    # longer flights are cheaper on this scenario (the front slopes down)
    dv = [p.art_scp.cost for p in study.points]
    assert dv[0] > dv[-1]
    assert study.art_batch_runtime_s > 0
    assert set(study.timing_s) == {
        "cvx_and_art",
        "refinements",
        "closure",
    }  # the phases (in pareto.json too) that ran
    assert 0 < sum(study.timing_s.values()) <= study.total_runtime_s


def test_the_front_is_the_best_converged_safe_refinement_whichever_warm_start(study):
    """SCP-min: at each flight time the cheaper of ART-SCP and CVX-SCP among those converged with
    c₁ = 0; the study's cheapest point is the lowest of those; a failed refinement never counts."""
    for p in study.points:
        ok = {
            m: p.method(m).cost
            for m in ("art_scp", "cvx_scp")
            if p.method(m).converged and p.method(m).c1 == 0
        }
        assert p.best_refined() == min(ok, key=ok.get)
        assert p.to_dict(trajectory=False)["best_refined"] == {
            "method": p.best_refined(),
            "dv": min(ok.values()),
        }
    point, method = study.cheapest()
    assert point.method(method).cost == min(
        min(p.art_scp.cost, p.cvx_scp.cost) for p in study.points
    )
    q = study.points[0]
    cheaper = "cvx_scp" if q.best_refined() == "art_scp" else "art_scp"
    failed = replace(q, **{cheaper: replace(q.method(cheaper), converged=False, cost=0.0)})
    assert failed.best_refined() == q.best_refined()  # an unconverged "cost 0" is not the front
    worse = replace(q, **{q.best_refined(): replace(q.method(q.best_refined()), c1=2)})
    assert worse.best_refined() == cheaper  # an unsafe one neither


def test_refinements_in_worker_processes_equal_the_serial_ones(study):
    """The study fixture ran its refinements on two worker processes; in this process one flight
    time gives the same bits (CVX-SCP; ART-SCP starts from a rollout batched with other flight
    times there, alone here: a guess that differs at rounding level, so a nearby optimum). Its
    flight was flown in one system with the study's other trajectories there, alone here: the
    same to the integrator's tolerance (the step sizes are chosen over the whole system)."""
    spec = pareto.representative(count=3)
    one = replace(spec, tof_min_s=spec.tof_max_s, count=1)
    serial = pareto.run(one, load(shipped("elliptic")), refine=True, workers=1)
    (p,) = serial.points
    q = study.points[-1]
    assert p.n_steps == q.n_steps
    np.testing.assert_array_equal(p.cvx_scp.controls, q.cvx_scp.controls)
    assert p.flown["cvx_scp"].terminal_miss_m == pytest.approx(
        q.flown["cvx_scp"].terminal_miss_m, abs=1e-4
    )
    assert p.flown["cvx_scp"].min_drift_margin_m == pytest.approx(
        q.flown["cvx_scp"].min_drift_margin_m, abs=1e-4
    )
    assert (
        p.art_scp.converged and q.art_scp.converged
    )  # from slightly different guesses: nearby optima
    assert p.art_scp.cost == pytest.approx(q.art_scp.cost, rel=3e-3)


RENDER_SCRIPT = """
import pickle, sys
from pathlib import Path
from tradespace.mission import figures, report
from tradespace.parallel import fork_safe

study = pickle.loads(Path(sys.argv[1]).read_bytes())
par, ser = Path(sys.argv[2]) / "par", Path(sys.argv[2]) / "ser"
par.mkdir(), ser.mkdir()
assert fork_safe()  # a fresh process: render forks
figs_p, plots_p = report.render(study, par, workers=2)
figs_s, plots_s = report.render(study, ser, workers=1)
assert list(figs_p) == list(figs_s) == list(figures.FILES)
for name in figures.FILES:
    assert figs_p[name] == par / figures.FILES[name]
    assert figs_p[name].read_bytes() == figs_s[name].read_bytes()
assert len({figs_p[n].read_bytes() for n in figures.FILES}) == 3  # three different panels
assert plots_p == plots_s and 'id="pareto-front"' in plots_p[0] and 'id="trajectories-rt"' in plots_p[1]
print("same")
"""


def test_the_report_drawn_on_forked_workers_is_the_one_drawn_here(study, tmp_path):
    """report.render: each figure drawn in its own forked worker gives the same PNG bytes and the
    same interactive divs as drawing them in one process, each under its own name (in a fresh
    process, where the fork is safe: this test process may hold threads of earlier tests)."""
    import pickle
    import subprocess
    import sys

    (tmp_path / "study.pkl").write_bytes(pickle.dumps(study))
    (tmp_path / "render.py").write_text(RENDER_SCRIPT)
    out = subprocess.run(
        [sys.executable, str(tmp_path / "render.py"), str(tmp_path / "study.pkl"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0 and out.stdout.strip() == "same", out.stdout + out.stderr


def test_infeasible_flight_time_is_reported_not_fatal(tmp_path):
    import warnings

    from tradespace.mission import figures

    spec = pareto.representative()
    short = pareto.TradeSpec(spec.chief, spec.x0, spec.xf_rtn, 0.3 * 3600, 0.3 * 3600, 1)
    res = pareto.run(short, load(shipped("elliptic")), refine=True)
    (p,) = res.points
    assert p.cvx.status != "optimal" and not p.cvx.usable and p.art is None and p.art_scp is None
    with (
        warnings.catch_warnings()
    ):  # nothing drawn: the figures are still written, with no warning for the user
        warnings.simplefilter("error")
        for draw in (figures.trajectories, figures.front, figures.runtime_violations):
            assert draw(res, tmp_path / f"{draw.__name__}.png").is_file()


def test_cli_writes_table_json_figures_and_self_contained_report(saved_study):
    out, text = saved_study
    assert "ART-SCP Δv" in text and "CVX-SCP Δv" in text and "report:" in text
    doc = json.loads((out / "pareto.json").read_text())
    assert len(doc["points"]) == 2
    for point in doc["points"]:
        assert {"tof_h", "n_steps", "cvx", "art", "art_scp", "cvx_scp"} <= set(point)
        for m in ("cvx", "art", "art_scp", "cvx_scp"):
            assert {"dv", "violations", "runtime_s"} <= set(point[m])
        assert {"converged", "iterations"} <= set(point["art_scp"])
        # every refined trajectory was flown through two-body + J2; the relaxation and the rollout were not
        for m in ("art_scp", "cvx_scp"):
            flown = point[m]["osculating"]
            assert (
                flown["initial_separation_m"] > 1e5
                and 0 <= flown["terminal_miss_m"] < flown["initial_separation_m"]
            )
            assert (
                flown["koz_margin_m"] >= flown["min_drift_margin_m"] - 1e-9
            )  # the KOZ sits inside the AE
            # after the osculating closure: within its trigger tolerance of the waypoint, outside the spheres
            assert flown["closure_rounds"] in (0, 1, 2) and flown["terminal_miss_m"] <= 5.0
            assert not flown["drift_enters_active"]
        assert "osculating" not in point["cvx"] and "osculating" not in point["art"]
        assert point["best_refined"]["method"] in ("art_scp", "cvx_scp")
    assert doc["fidelity"] == "mean-j2"
    assert "cheapest passively safe trajectory:" in text and "whichever warm start" in text
    assert (
        "miss m" in text
        and "margin m" in text
        and "two-body + J2" in text
        and "osculating closure" in text
    )
    for name in ("trajectories_rt.png", "pareto_front.png", "runtime_violations.png"):
        assert (out / name).stat().st_size > 10_000
    html = (out / "report.html").read_text()
    assert html.count('<img alt="') == 3 and 'src="http' not in html and "<link " not in html
    # the start as element differences too: the paper's a·eROE are δa = −15697 m, δM = −1.7156° about its target
    assert "servicer − target" in html and "δa = -15696.9 m" in html and "δM = -1.7156°" in html


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "tradespace.cli", "pareto", *args], capture_output=True, text=True
    )


@pytest.mark.parametrize(
    "args, match",
    [
        (["--target", "20000,0.1,30,0,0,0"], "trained range 6500 .. 11000"),
        (["--target", "9500,1.2,30,0,0,0"], "eccentricity"),
        (["--tof-max", "9"], "context"),
        (["--tof-max", "9", "--force"], "context"),
        (["--tof-min", "5", "--tof-max", "4.5"], "shorter"),
        (["--tof-min", "nan"], "--tof-min must be"),
        (["--initial-roe", "1,2,3"], "expected 6"),
        (["--initial-elements", "-15000,2e-4,nan,0,0,-1.7"], "--initial-elements"),
        (
            ["--target", "9500,0.1,179.985,0,0,0"],
            "invalid elements",
        ),  # the default start's δi > 0 leaves [0°, 180°]
        (["--object", "VANGUARD 1"], "--catalog"),
        (["--model", "/nonexistent/model"], "no such checkpoint"),
    ],
)
def test_cli_refuses_bad_input_in_one_line(args, match, tmp_path):
    r = _cli(*args, "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_cli_force_runs_outside_the_trained_range_with_a_warning(tmp_path):
    r = _cli(
        "--target",
        "12000,0.1,30,0,0,0",
        "--count",
        "1",
        "--no-refine",
        "--force",
        "--out",
        str(tmp_path / "f"),
    )
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr and "outside the trained range" in r.stderr
    assert "outside the trained range" in (tmp_path / "f" / "report.html").read_text()


@pytest.mark.skipif(not CATALOG.exists(), reason="shared catalog not present")
def test_cli_target_from_a_catalog(tmp_path):
    r = _cli(
        "--catalog",
        str(CATALOG),
        "--object",
        "5",
        "--count",
        "1",
        "--no-refine",
        "--json",
        "--out",
        str(tmp_path / "c"),
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert "VANGUARD 1" in doc["target"]["name"] and doc["target"]["e"] == pytest.approx(0.1843365)
    # no start given: the representative scenario's element offsets about this target
    t = doc["target"]
    chief = OrbitalElements(
        t["a_km"] * 1e3, t["e"], *np.radians([t["i_deg"], t["raan_deg"], t["argp_deg"], t["M_deg"]])
    )
    np.testing.assert_allclose(
        doc["initial_roe_m"], scenarios.REPRESENTATIVE.start().x0(chief), atol=1e-6
    )
    assert set(doc["timing_s"]) == {
        "cvx_and_art"
    }  # no refinement, no flights: only the phase that ran


def test_verify_reflies_a_saved_study_and_a_saved_trajectory(saved_study, tmp_path, capsys):
    """`tradespace verify` flies what a pareto.json holds and finds the study's own flights (the
    same controls from the same osculating start); a bad file is one line and exit code 2."""
    from tradespace.mission import verify

    out, _ = saved_study
    doc = json.loads((out / "pareto.json").read_text())
    assert main(["verify", str(out / "pareto.json"), "--json"]) == 0
    flown = json.loads(capsys.readouterr().out)
    assert [f["label"].split()[-1] for f in flown] == ["ART-SCP", "CVX-SCP"] * 2
    for f, (point, m) in zip(
        flown, [(pt, m) for pt in doc["points"] for m in ("art_scp", "cvx_scp")]
    ):
        assert f["safe"] and f["n_steps"] == point["n_steps"]
        assert f["terminal_miss_m"] == pytest.approx(
            point[m]["osculating"]["terminal_miss_m"], rel=1e-5, abs=1e-4
        )
        assert f["min_drift_margin_m"] == pytest.approx(
            point[m]["osculating"]["min_drift_margin_m"], rel=1e-6
        )
    every = verify.read(out / "pareto.json", everything=True)
    assert [t.refined for t in every] == [True, True, False, False] * 2
    bad = tmp_path / "bad.json"
    bad.write_text('{"points": [{"tof_h": 1}]}')
    assert main(["verify", str(bad)]) == 2
    assert "malformed" in capsys.readouterr().err
    bad.write_text("not json")
    assert main(["verify", str(bad)]) == 2
    # an unsafe refinement is exit code 1: the CVX relaxation's controls (it enters), relabelled as a refinement
    doc["points"] = doc["points"][:1]
    doc["points"][0]["art_scp"]["controls_mps"] = doc["points"][0]["cvx"]["controls_mps"]
    doc["points"][0]["cvx_scp"] = None
    (tmp_path / "unsafe.json").write_text(json.dumps(doc))
    assert main(["verify", str(tmp_path / "unsafe.json")]) == 1
    assert "NOT SAFE" in capsys.readouterr().out
