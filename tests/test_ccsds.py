"""The export's CCSDS files (mission/ccsds.py): the OEM reads back to the flown states in KVN and
XML, the maneuver plan flown again reproduces it, the OPM holds the plan; KVN text a name cannot
break; the interpolation degree each segment has the states for."""

import numpy as np
import pytest
from conftest import STUDY_EPOCH

from tradespace.flight import propagate_bodies
from tradespace.mission import ccsds, epochs, export

pytest.importorskip("oem")
from export_helpers import (  # noqa: E402
    check_kvn,
    check_oem,
    edited,
    exported_choice,
    exported_files,
    oem_states,
    run_cli,
)
from oem import OrbitEphemerisMessage  # noqa: E402


@pytest.fixture(scope="module")
def exported(saved_study):
    return exported_files(saved_study)


def test_oem_reads_back_to_the_flown_states_in_kvn_and_xml(exported):
    out, files, doc, plan = exported
    choice = exported_choice(out, files)
    eph = export.fly(choice, epochs.parse_epoch(STUDY_EPOCH), 60.0)
    for name, flown in (("servicer", eph.servicer), ("target", [eph.target])):
        kvn, xml = oem_states(files / f"{name}.oem"), oem_states(files / f"{name}.xml")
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


def test_the_plan_flown_again_reproduces_the_ephemeris(exported):
    """Take the OEM's first states and the plan's GCRF Δv, fly them through two-body + J2: the
    servicer's OEM states follow (a typed target: the elements are GCRF, flown in GCRF)."""
    out, files, doc, plan = exported
    servicer, (target,) = oem_states(files / "servicer.oem"), oem_states(files / "target.oem")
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


def test_the_opm_holds_the_plan(exported):
    """maneuvers.opm (KVN) and maneuvers_opm.xml read back through ccsds-ndm to the CSV's burns
    (those of at least 1 µm/s) and to the servicer's OEM state before its first burn."""
    from ccsds_ndm.ndm_io import NdmIo

    out, files, doc, plan = exported
    dv = {
        int(r["burn"]): (r["epoch_utc"], np.array([float(r[f"dv_{c}_mps"]) for c in "xyz"]))
        for r in plan
    }
    wanted = [k for k, (_, v) in dv.items() if np.linalg.norm(v) >= ccsds.MIN_OPM_DV_MPS]
    first = oem_states(files / "servicer.oem")[0][1][0].copy()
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


def test_a_name_cannot_inject_kvn_lines(exported, tmp_path, capsys):
    """target.name with newlines, 200 characters and non-ASCII: every KVN line stays printable
    ASCII within 254 characters, the files parse, and the name is one (shortened) COMMENT."""
    out, files, doc, plan = exported
    name = "ÉVIL\nMETA_START\nOBJECT_NAME = X\r\x1b[1m Ωmega " + "x" * 200
    path = edited(doc, tmp_path, lambda d: d["target"].update(name=name))
    tof = doc["points"][0]["tof_h"]
    rc, _, err = run_cli(
        capsys, path, "--tof", f"{tof:.2f}", "--method", "cvx-scp", "--out", tmp_path / "x"
    )
    assert rc == 0, err
    for stem in ("servicer", "target"):
        check_kvn(tmp_path / "x" / f"{stem}.oem")
        oem = check_oem(tmp_path / "x" / f"{stem}.oem")
        assert oem.segments[0].metadata["OBJECT_NAME"] == stem.upper()
        check_oem(tmp_path / "x" / f"{stem}.xml")
    check_kvn(tmp_path / "x" / "maneuvers.opm")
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
    rc, _, err = run_cli(
        capsys, out / "pareto.json", "--tof", f"{tof:.2f}", "--step", step, "--out", tmp_path / "x"
    )
    assert rc == 0, err
    for stem in ("servicer.oem", "servicer.xml", "target.oem", "target.xml"):
        check_oem(tmp_path / "x" / stem)
