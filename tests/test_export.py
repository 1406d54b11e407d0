"""Export (tradespace export, pareto --export): the OEM reads back to the flown states, agrees with
the study's relative states, and the maneuver plan flown again reproduces it; frames; bad input."""

import csv
import json

import numpy as np
import pytest
from conftest import STUDY_EPOCH

from tradespace import roe
from tradespace.errors import InputError
from tradespace.flight import propagate_bodies
from tradespace.mission import export
from tradespace.orbits import elements_to_rv, propagate_mean

pytest.importorskip("oem")
from oem import OrbitEphemerisMessage  # noqa: E402


def _states(path):
    """(epochs as astropy Time, states (n, 6) m, m/s) per segment of an OEM file, read by the library."""
    segments = []
    for seg in OrbitEphemerisMessage.open(str(path)).segments:
        states = list(seg.states)
        segments.append(
            (
                [s.epoch for s in states],
                np.array([np.r_[s.position, s.velocity] for s in states]) * 1e3,
            )
        )
    return segments


@pytest.fixture(scope="module")
def exported(saved_study):
    out, text = saved_study
    files = out / "export"
    assert "export:" in text and (files / "servicer.oem").exists()
    doc = json.loads((out / "pareto.json").read_text())
    plan = list(csv.DictReader((files / "maneuvers.csv").open()))
    return out, files, doc, plan


def _exported_choice(out, files) -> export.Choice:
    """The trajectory `pareto --export` chose, as its OEM's COMMENT names it."""
    comment = (files / "servicer.oem").read_text()
    tof = float(comment.split("flight time ")[1].split(" h")[0])
    method = "art-scp" if "ART-SCP" in comment.splitlines()[3] else "cvx-scp"
    return export.choose(out / "pareto.json", tof, method)


def test_oem_reads_back_to_the_flown_states_in_kvn_and_xml(exported):
    out, files, doc, plan = exported
    choice = _exported_choice(out, files)
    eph = export.fly(choice, export.parse_epoch(STUDY_EPOCH), 60.0)
    for name, flown in (("servicer", eph.servicer), ("target", [eph.target])):
        kvn, xml = _states(files / f"{name}.oem"), _states(files / f"{name}.xml")
        assert len(kvn) == len(xml) == len(flown)
        for (t_k, x_k), (t_x, x_x), want in zip(kvn, xml, flown):
            np.testing.assert_allclose(
                x_k, want, rtol=1e-12, atol=1e-5
            )  # 15 significant digits in km
            np.testing.assert_allclose(x_x, x_k, rtol=0, atol=1e-9)
            assert [str(a) for a in t_k] == [str(b) for b in t_x]
    seg0 = OrbitEphemerisMessage.open(str(files / "servicer.oem")).segments[0]
    assert seg0.metadata["REF_FRAME"] == "GCRF" and seg0.metadata["TIME_SYSTEM"] == "UTC"
    assert str(kvn[0][0][0]).startswith("2026-12-16T00:00:00")
    assert len(plan) == choice.trajectory.problem.n_steps == len(eph.servicer) + 1


def test_relative_states_agree_with_the_study(exported):
    """At every burn epoch the ephemerides, differenced and rotated to the target's RTN frame, are the
    study's trajectory to within the mean-vs-osculating model error (J2's short-period terms)."""
    out, files, doc, plan = exported
    servicer, (target,) = _states(files / "servicer.oem"), _states(files / "target.oem")
    t_target = np.array([(t - target[0][0]).sec for t in target[0]])
    choice = _exported_choice(out, files)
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


def test_the_plan_flown_again_reproduces_the_ephemeris(exported):
    """Take the OEM's first states and the plan's GCRF Δv, fly them through two-body + J2: the
    servicer's OEM states follow (a typed target: the elements are GCRF, flown in GCRF)."""
    out, files, doc, plan = exported
    servicer, (target,) = _states(files / "servicer.oem"), _states(files / "target.oem")
    dv = np.array([[float(row[f"dv_{c}_mps"]) for c in "xyz"] for row in plan])
    for (
        row
    ) in plan:  # the magnitude column is the RTN vector's norm, and the GCRF vector has the same
        k = int(row["burn"])
        assert abs(np.linalg.norm(dv[k]) - float(row["dv_mps"])) < 1e-8
    r = np.stack([target[1][0, :3], servicer[0][1][0, :3]])
    v = np.stack([target[1][0, 3:], servicer[0][1][0, 3:]])
    worst = 0.0
    for k, (times, states) in enumerate(servicer):
        if k:
            v[1] = v[1] + dv[k]
            worst = max(
                worst,
                np.linalg.norm(r[1] - states[0, :3]),
                1e3 * np.linalg.norm(v[1] - states[0, 3:]),
            )
        dt = (times[-1] - times[0]).sec
        rr, vv = propagate_bodies(r, v, dt, 2)
        r, v = rr[-1].copy(), vv[-1].copy()
        worst = max(worst, np.linalg.norm(r[1] - states[-1, :3]))
    assert worst < 0.05, worst  # m (and mm/s): the printed precision and the integrator's tolerance


def test_teme_states_are_rotated_to_gcrf():
    """Catalog elements are TEME of date; GCRF differs from it by precession-nutation since J2000
    (≈ 0.3° in 2022): the rotation keeps lengths and moves directions by that much."""
    epoch = export.parse_epoch("2022-01-22T13:23:06.236Z")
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


def test_the_opm_holds_the_plan(exported):
    """maneuvers.opm (KVN) and maneuvers_opm.xml read back through ccsds-ndm to the CSV's burns
    (those of at least 1 µm/s) and to the servicer's OEM state before its first burn."""
    from ccsds_ndm.ndm_io import NdmIo

    out, files, doc, plan = exported
    dv = {
        int(r["burn"]): (r["epoch_utc"], np.array([float(r[f"dv_{c}_mps"]) for c in "xyz"]))
        for r in plan
    }
    wanted = [k for k, (_, v) in dv.items() if np.linalg.norm(v) >= export.MIN_OPM_DV_MPS]
    first = _states(files / "servicer.oem")[0][1][0].copy()
    first[3:] -= dv[0][1]
    for name in ("maneuvers.opm", "maneuvers_opm.xml"):
        opm = NdmIo().from_path(files / name)
        data = opm.body.segment.data
        assert opm.body.segment.metadata.ref_frame == "GCRF"
        sv = data.state_vector
        got = 1e3 * np.array(
            [sv.x.value, sv.y.value, sv.z.value, sv.x_dot.value, sv.y_dot.value, sv.z_dot.value]
        )
        np.testing.assert_allclose(got, first, rtol=0, atol=1e-4)
        assert len(data.maneuver_parameters) == len(wanted) > 0
        for k, man in zip(wanted, data.maneuver_parameters):
            assert (
                man.man_epoch_ignition == dv[k][0].removesuffix("Z") and man.man_ref_frame == "GCRF"
            )
            got = 1e3 * np.array([man.man_dv_1.value, man.man_dv_2.value, man.man_dv_3.value])
            np.testing.assert_allclose(got, dv[k][1], rtol=0, atol=2e-9)


# ----- files other tools can read; times; numbers (issue 43) ----------------------------------------


def _edited(doc, tmp_path, edit, name="pareto.json"):
    """A copy of the study's pareto.json with ``edit`` applied (returns its path)."""
    doc = json.loads(json.dumps(doc))
    edit(doc)
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def _cli(capsys, *args):
    """(exit code, stdout, stderr) of `tradespace export ...`."""
    from tradespace.cli import main

    rc = main(["export", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def _refused(capsys, match, *args):
    try:
        rc, _, err = _cli(capsys, *args)
    except SystemExit as exc:  # argparse: the option's own bounds
        rc, err = exc.code, capsys.readouterr().err
        err = err.strip().splitlines()[-1]
        err = "tradespace: error:" + err.split("error:", 1)[1] if "error:" in err else err
    assert rc == 2 and err.startswith("tradespace: error:") and len(err.splitlines()) == 1, err
    assert match in err, err
    return err


def _check_kvn(path):
    """Every line of a KVN file: printable ASCII, at most 254 characters (CCSDS 502.0-B-2)."""
    for line in path.read_bytes().decode("ascii").splitlines():
        assert len(line) <= 254 and all(" " <= c <= "~" for c in line), line


def _check_oem(path):
    """The file parses with the oem library, and every segment interpolates between its states
    at the degree it declares, which it has the states for."""
    for seg in OrbitEphemerisMessage.open(str(path)).segments:
        states = list(seg.states)
        degree = seg.metadata["INTERPOLATION_DEGREE"]
        assert degree == min(7, len(states) - 1) and seg.metadata["INTERPOLATION"] == "LAGRANGE"
        a, b = states[0], states[1]
        mid = seg(a.epoch + (b.epoch - a.epoch) / 2)
        assert (
            np.linalg.norm(mid.position - (a.position + b.position) / 2)
            < 0.05 * (np.linalg.norm(b.position - a.position) + 1e-9) + 1.0
        )  # km: between its neighbours
    return OrbitEphemerisMessage.open(str(path))


def test_a_name_cannot_inject_kvn_lines(exported, tmp_path, capsys):
    """target.name with newlines, 200 characters and non-ASCII: every KVN line stays printable
    ASCII within 254 characters, the files parse, and the name is one (shortened) COMMENT."""
    out, files, doc, plan = exported
    name = "ÉVIL\nMETA_START\nOBJECT_NAME = X\r\x1b[1m Ωmega " + "x" * 200
    path = _edited(doc, tmp_path, lambda d: d["target"].update(name=name))
    tof = doc["points"][0]["tof_h"]
    rc, _, err = _cli(
        capsys, path, "--tof", f"{tof:.2f}", "--method", "cvx-scp", "--out", tmp_path / "x"
    )
    assert rc == 0, err
    for stem in ("servicer", "target"):
        _check_kvn(tmp_path / "x" / f"{stem}.oem")
        oem = _check_oem(tmp_path / "x" / f"{stem}.oem")
        assert oem.segments[0].metadata["OBJECT_NAME"] == stem.upper()
        _check_oem(tmp_path / "x" / f"{stem}.xml")
    _check_kvn(tmp_path / "x" / "maneuvers.opm")
    text = (tmp_path / "x" / "servicer.oem").read_text()
    assert text.splitlines().count("META_START") == len(
        OrbitEphemerisMessage.open(str(tmp_path / "x" / "servicer.oem")).segments
    )
    (line,) = [s for s in text.splitlines() if "target EVIL META_START OBJECT_NAME = X" in s]
    assert "?mega" in line and line.endswith("...")
    from ccsds_ndm.ndm_io import NdmIo

    assert NdmIo().from_path(tmp_path / "x" / "maneuvers.opm").body.segment.data.maneuver_parameters


@pytest.mark.parametrize("step", ["60", "63.5", "100", "300", "440.8", "3600"])
def test_the_interpolation_degree_fits_the_states_of_each_segment(exported, tmp_path, capsys, step):
    """Degree min(7, states − 1) per segment: at any step the oem library interpolates every segment
    (a step of 3600 s, above the burn interval, leaves two states per arc: degree 1)."""
    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    rc, _, err = _cli(
        capsys, out / "pareto.json", "--tof", f"{tof:.2f}", "--step", step, "--out", tmp_path / "x"
    )
    assert rc == 0, err
    for stem in ("servicer.oem", "servicer.xml", "target.oem", "target.xml"):
        _check_oem(tmp_path / "x" / stem)


def test_an_export_across_a_leap_second(exported, tmp_path, capsys):
    """--epoch 2016-12-31T23:59:05Z: samples 55.1 s apart in SI seconds, one of them 23:59:60.100
    (astropy's UTC); the files parse back to the same SI spacing across the leap second."""
    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    args = ("--tof", f"{tof:.2f}", "--epoch", "2016-12-31T23:59:05Z", "--out", tmp_path / "x")
    rc, _, err = _cli(capsys, out / "pareto.json", *args)
    assert rc == 0, err
    text = (tmp_path / "x" / "servicer.oem").read_text()
    assert "2016-12-31T23:59:60.100000 " in text
    for stem in ("servicer.oem", "servicer.xml", "target.oem", "target.xml"):
        oem = _check_oem(tmp_path / "x" / stem)
        epochs = [s.epoch for seg in oem.segments for s in seg.states]
        steps = np.diff([(t - epochs[0]).sec for t in epochs])
        assert np.all((np.abs(steps - 55.1) < 1e-5) | (np.abs(steps) < 1e-5)), steps
    rows = list(csv.DictReader((tmp_path / "x" / "maneuvers.csv").read_text().splitlines()))
    assert (
        rows[1]["epoch_utc"] == "2017-01-01T00:06:24.800Z"
    )  # 440.8 SI seconds, one of them 23:59:60
    # `pareto --export` takes the same path: its leap-second epochs no longer raise after pareto.json


def test_a_burn_inside_a_leap_second_is_refused(exported, tmp_path, capsys):
    """A segment boundary (the epoch or a burn) inside 23:59:60: the oem library cannot read a
    START_TIME there; refused in one line before anything is written."""
    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    _refused(
        capsys,
        "leap second",
        out / "pareto.json",
        "--tof",
        f"{tof:.2f}",
        "--epoch",
        "2016-12-31T23:59:60.5Z",
        "--out",
        tmp_path / "x",
    )
    assert not (tmp_path / "x").exists()
    # burn 1 at 23:59:60.3 (the epoch 440.8 s before it, in SI seconds)
    _refused(
        capsys,
        "burn 1",
        out / "pareto.json",
        "--tof",
        f"{tof:.2f}",
        "--epoch",
        "2016-12-31T23:52:39.5Z",
        "--out",
        tmp_path / "x",
    )


@pytest.mark.parametrize(
    "epoch, match",
    [
        ("2017-06-30T23:59:60Z", "no leap second"),
        ("2016-12-31T23:59:61Z", "not a valid UTC time"),
        ("2016-12-31T23:60:00Z", "not a valid UTC time"),
        ("2016-13-01T00:00:00Z", "not a valid UTC time"),
        ("2016-02-30T00:00:00Z", "not a valid UTC time"),
        ("2016-12-31T24:00:00Z", "not a valid UTC time"),
        ("1800-01-01T00:00:00Z", "1960"),
        ("2200-01-01T00:00:00Z", "1960-2099"),
        ("2016-12-31 23:59:59", "not an ISO 8601 UTC epoch"),
        ("yesterday", "not an ISO 8601 UTC epoch"),
    ],
)
def test_invalid_epochs_are_refused_in_one_line(epoch, match):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ErfaWarning ('dubious year', 'after end of day')
        with pytest.raises(InputError, match=match) as err:
            export.parse_epoch(epoch)
    assert "\n" not in str(err.value)


def test_valid_epochs_parse_without_warnings():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert export.parse_epoch("2016-12-31T23:59:60.5Z").ymdhms[5] == 60.5
        assert export.parse_epoch("1960-01-01T00:00:00Z").isot == "1960-01-01T00:00:00.000"
        assert export.parse_epoch("2099-12-31T23:59:59.999Z").isot.startswith("2099")
        assert export.parse_epoch(" 2026-12-16T00:00:00.000z ").isot == "2026-12-16T00:00:00.000"


def test_a_far_future_export_writes_no_warning(exported, tmp_path, capsys):
    """2090: past the leap-second table (ERFA's 'dubious year'); UTC is extrapolated (no new leap
    second), and nothing is printed on stderr."""
    import warnings

    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rc, _, err = _cli(
            capsys,
            out / "pareto.json",
            "--tof",
            f"{tof:.2f}",
            "--epoch",
            "2090-06-01T00:00:00Z",
            "--out",
            tmp_path / "x",
        )
    assert rc == 0 and err == "", err
    with export.quiet_utc():  # the oem library's reading of 2090 epochs: ERFA's own warning
        _check_oem(tmp_path / "x" / "target.oem")
    _refused(
        capsys,
        "2100",
        out / "pareto.json",
        "--tof",
        f"{tof:.2f}",
        "--epoch",
        "2099-12-31T23:00:00Z",
        "--out",
        tmp_path / "y",
    )  # the flight would end in 2100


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
    _refused(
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
    path = _edited(doc, tmp_path, edit)
    tof = doc["points"][0]["tof_h"] if tof is None else tof
    err = _refused(
        capsys, match, path, "--tof", f"{tof:.2f}", "--method", "cvx-scp", "--out", tmp_path / "x"
    )
    assert "version 2;" not in err or "version 3" in err
    assert not (tmp_path / "x").exists()
