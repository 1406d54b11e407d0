"""Export (tradespace export, pareto --export): the flight agrees with the study's relative states;
frames; bad requests and malformed files refused in one line; the step and the samples bounded."""

import json

import numpy as np
import pytest

from tradespace import roe
from tradespace.errors import InputError
from tradespace.mission import epochs, export
from tradespace.orbits import elements_to_rv, propagate_mean

pytest.importorskip("oem")
from export_helpers import (  # noqa: E402
    edited,
    exported_choice,
    exported_files,
    oem_states,
    refused,
)


@pytest.fixture(scope="module")
def exported(saved_study):
    return exported_files(saved_study)


def test_relative_states_agree_with_the_study(exported):
    """At every burn epoch the ephemerides, differenced and rotated to the target's RTN frame, are the
    study's trajectory to within the mean-vs-osculating model error (J2's short-period terms)."""
    out, files, doc, plan = exported
    servicer, (target,) = oem_states(files / "servicer.oem"), oem_states(files / "target.oem")
    t_target = np.array([(t - target[0][0]).sec for t in target[0]])
    choice = exported_choice(out, files)
    p = choice.trajectory.problem
    point = next(pt for pt in doc["points"] if abs(pt["tof_h"] - choice.tof_h) < 0.005)
    # the study's mean a·ROE at t_k, mapped exactly (no linear Ψ: its second-order error is km at 250 km)
    x = np.asarray(point[choice.method]["states_m"]) / float(p.chief.a)
    chief_k = propagate_mean(p.chief, np.arange(p.n_steps) * p.dt)
    r_c, v_c = elements_to_rv(chief_k)
    r_d, v_d = elements_to_rv(roe.to_elements(chief_k, x, p.kind))
    study_rtn = roe.eci_to_rtn(r_c, v_c, r_d, v_d)
    errors, separations = [], []
    for k, (times, states) in enumerate(servicer):
        j = int(np.argmin(np.abs(t_target - k * p.dt)))
        assert abs(t_target[j] - k * p.dt) < 1e-3
        rel = roe.eci_to_rtn(target[1][j, :3], target[1][j, 3:], states[0, :3], states[0, 3:])
        errors.append(np.linalg.norm(rel[:3] - study_rtn[k, :3]))
        separations.append(np.linalg.norm(study_rtn[k, :3]))
    errors, separations = np.array(errors), np.array(separations)
    # measured on this study: at most 1.8e-3 of the separation (168 m at 250 km), median 5.9e-4: the
    # short-period J2 terms of the relative motion, which the mean elements leave out by definition
    print(
        "relative position error / separation: max",
        np.max(errors / separations),
        "median",
        np.median(errors / separations),
        "max m",
        errors.max(),
    )
    assert np.max(errors / separations) < 3e-3, np.max(errors / separations)
    assert separations[0] > 1e5 and errors[0] < 3e-3 * separations[0]


def test_teme_states_are_rotated_to_gcrf():
    """Catalog elements are TEME of date; GCRF differs from it by precession-nutation since J2000
    (≈ 0.3° in 2022): the rotation keeps lengths and moves directions by that much."""
    epoch = epochs.parse_epoch("2022-01-22T13:23:06.236Z")
    rng = np.random.default_rng(3)
    r, v = rng.normal(size=(4, 3)) * 7e6, rng.normal(size=(4, 3)) * 7e3
    t = np.array([0.0, 600.0, 3600.0, 21600.0])
    out = export._to_output(epoch, "TEME")(t, r, v)
    np.testing.assert_allclose(
        np.linalg.norm(out[:, :3], axis=1), np.linalg.norm(r, axis=1), rtol=1e-12
    )
    angle = np.degrees(np.arccos(np.sum(out[:, :3] * r, 1) / np.linalg.norm(r, axis=1) ** 2))
    assert np.all((angle > 0.05) & (angle < 0.5)), angle
    same = export._to_output(epoch, "GCRF")(t, r, v)
    np.testing.assert_array_equal(same, np.concatenate([r, v], 1))


@pytest.mark.parametrize(
    "edit, args, match",
    [
        (lambda d: d.pop("version"), dict(), "version 1; export reads version 2"),
        (lambda d: None, dict(tof_h=3.0), "no flight time 3 h; it has"),
        (
            lambda d: d["points"][0]["art_scp"].update(converged=False, status="iteration_limit"),
            dict(method="art-scp"),
            "did not converge",
        ),
        (lambda d: None, dict(method="scp"), "--method must be one of"),
        (lambda d: d["target"].update(epoch_utc=None), dict(), "no epoch"),
    ],
)
def test_bad_requests_are_one_line(exported, tmp_path, edit, args, match):
    out, files, doc, plan = exported
    doc = json.loads(json.dumps(doc))
    edit(doc)
    path = tmp_path / "pareto.json"
    path.write_text(json.dumps(doc))
    kw = {"tof_h": doc["points"][0]["tof_h"], "method": "art-scp", **args}
    with pytest.raises(InputError, match=match) as err:
        export.prepare(path, kw["tof_h"], kw["method"])
    assert "\n" not in str(err.value)


def test_a_method_that_was_not_run_is_one_line(exported, tmp_path):
    """A refined method with no trajectory at a flight time (the one the point's best_refined does
    not name, so that the file stays consistent): one line."""
    out, files, doc, plan = exported
    doc = json.loads(json.dumps(doc))
    point = doc["points"][0]
    key = "cvx_scp" if point.get("best_refined", {}).get("method") == "art_scp" else "art_scp"
    point[key] = None
    path = tmp_path / "pareto.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=f"no {key.upper().replace('_', '-')} trajectory") as err:
        export.prepare(path, point["tof_h"], key.replace("_", "-"))
    assert "\n" not in str(err.value)


def test_cli_export_and_its_errors(exported, tmp_path, capsys):
    from tradespace.cli import main

    out, files, doc, plan = exported
    tof = doc["points"][1]["tof_h"]
    assert (
        main(
            [
                "export",
                str(out / "pareto.json"),
                "--tof",
                f"{tof:.2f}",
                "--method",
                "cvx-scp",
                "--step",
                "300",
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 0
    )
    assert (tmp_path / "x" / "target.xml").exists() and "maneuvers.csv" in capsys.readouterr().out
    assert (
        main(["export", str(out / "pareto.json"), "--tof", "9", "--out", str(tmp_path / "y")]) == 2
    )
    err = capsys.readouterr().err
    assert (
        err.startswith("tradespace: error:")
        and "no flight time 9 h" in err
        and len(err.splitlines()) == 1
    )
    assert (
        main(["export", str(tmp_path / "none.json"), "--tof", "5", "--out", str(tmp_path / "z")])
        == 2
    )
    assert "no such file" in capsys.readouterr().err


@pytest.mark.parametrize(
    "step, match",
    [
        ("1e300", "--step must be between 0.1 and 3600"),
        ("1e-6", "--step must be between 0.1 and 3600"),
        ("0.05", "--step must be between 0.1 and 3600"),
        ("nan", "--step must be between 0.1 and 3600"),
        ("-60", "--step must be between 0.1 and 3600"),
        ("abc", "--step must be a number"),
    ],
)
def test_the_step_is_bounded(exported, tmp_path, capsys, step, match):
    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    refused(
        capsys,
        match,
        out / "pareto.json",
        "--tof",
        f"{tof:.2f}",
        "--step",
        step,
        "--out",
        tmp_path / "x",
    )
    assert not (tmp_path / "x").exists()


def test_the_number_of_samples_is_bounded(exported):
    """Within the step's bounds the samples of one ephemeris are at most MAX_SAMPLES (a long flight
    at 1 s): refused in one line before flying."""
    out, files, doc, plan = exported
    tof = doc["points"][1]["tof_h"]
    choice, epoch = export.prepare(out / "pareto.json", tof, "art-scp", step_s=1.0)
    assert export.samples_of(choice.trajectory.problem, 1.0) < export.MAX_SAMPLES
    with pytest.raises(InputError, match="samples") as err:
        export.check_samples(choice.trajectory.problem, 1.0, max_samples=1000)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "edit, tof, match",
    [
        (lambda d: d["points"][0].update(tof_h=float("nan")), None, "tof_h"),
        (lambda d: d["points"][0].update(tof_h=float("nan")), 1000.0, "tof_h"),
        (lambda d: d["points"][0].update(tof_h=float("inf")), None, "tof_h"),
        (lambda d: d["points"][0].update(tof_h="4.16"), None, "tof_h"),
        (lambda d: d["points"][0].update(tof_h=9.0), 9.0, "tof_h"),  # not its n_steps × Δt
        (lambda d: None, 1000.0, "no flight time 1000 h"),
        (lambda d: d["target"].update(frame=None), None, "frame"),
        (lambda d: d["target"].pop("frame"), None, "frame"),
        (lambda d: d["target"].update(frame=7), None, "frame"),
        (lambda d: d.update(version="2"), None, "'2' is not a version number"),
        (lambda d: d.update(version=2.0), None, "2.0 is not a version number"),
        (lambda d: d.update(version=True), None, "True is not a version number"),
        (lambda d: d.update(version=3), None, "version 3; export reads version 2"),
        (lambda d: d.update(format="other"), None, "not a pareto.json"),
        (lambda d: d["target"].update(name=None), None, "name"),
    ],
)
def test_malformed_files_are_refused_in_one_line(exported, tmp_path, capsys, edit, tof, match):
    """NaN, inf or a string as a flight time, a flight time that is not the trajectory's, a null or
    missing frame (version 2 always writes one: never taken as GCRF), a version that is not a
    number: the file is malformed, in one line, whatever --tof asks."""
    out, files, doc, plan = exported
    path = edited(doc, tmp_path, edit)
    tof = doc["points"][0]["tof_h"] if tof is None else tof
    err = refused(
        capsys, match, path, "--tof", f"{tof:.2f}", "--method", "cvx-scp", "--out", tmp_path / "x"
    )
    assert "version 2;" not in err or "version 3" in err
    assert not (tmp_path / "x").exists()
