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
        (
            lambda d: d["points"][0].update(art_scp=None),
            dict(method="art-scp"),
            "no ART-SCP trajectory",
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
