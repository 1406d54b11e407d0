"""`tradespace verify` is an independent check: it recomputes every figure from the file's states and
the scenario's parameters, and nothing in the file makes it check less (issue 43, classes 1 and 6).

Each test edits a copy of the session's saved study (`saved_study`: `pareto --count 2 --export`) or
of a `solve --json` trajectory and runs `tradespace verify` on it through ``main``: a check that
fails is exit code 1 naming the trajectory and the check, a malformed file one line and exit 2.
"""

import copy
import json

import pytest

from tradespace.cli import main
from tradespace.mission import verify


@pytest.fixture(scope="module")
def study(saved_study):
    """The saved study's pareto.json, as a document."""
    out, _ = saved_study
    return json.loads((out / "pareto.json").read_text())


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """`solve --json` of one LEO instance: by SCvx* (scp) and by the relaxation (cvx)."""
    import contextlib
    import io

    out = {}
    for method in ("scp", "cvx"):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(["solve", "--scenario", "leo", "--method", method, "--json"]) == 0
        out[method] = json.loads(buf.getvalue())
    return out


def _verify(tmp_path, capsys, doc, *args, raw: str | None = None):
    """(exit code, stdout, stderr) of `tradespace verify` on ``doc`` written to a file."""
    path = tmp_path / "tampered.json"
    path.write_text(raw if raw is not None else json.dumps(doc))
    capsys.readouterr()
    rc = main(["verify", str(path), *args])
    out, err = capsys.readouterr()
    return rc, out, err


def _one_point(doc: dict) -> dict:
    """A copy of the study with its first flight time only (fewer flights per test)."""
    doc = copy.deepcopy(doc)
    doc["points"] = doc["points"][:1]
    return doc


def _label(doc: dict, method: str = "ART-SCP", j: int = 0) -> str:
    return f"{doc['points'][j]['tof_h']:.2f} h {method}"


def _malformed(rc: int, err: str, *words: str) -> None:
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, err


def test_a_valid_study_passes_every_check(study, tmp_path, capsys):
    rc, out, _ = _verify(tmp_path, capsys, study)
    assert rc == 0, out
    rows = [line for line in out.splitlines()[1:-1]]
    assert len(rows) == 4 and all(row.endswith("safe") for row in rows), out
    assert "all 4 refined passively safe" in out
    rc, out, _ = _verify(tmp_path, capsys, study, "--json")
    assert rc == 0
    for f in json.loads(out):
        assert f["passed"] and f["failures"] == [] and f["safe"]
        assert f["terminal_miss_m"] < verify.MAX_TERMINAL_MISS_M
        assert f["terminal_velocity_miss_mps"] < verify.MAX_TERMINAL_VELOCITY_MISS_MPS
        assert f["max_burn_mps"] <= 7.0


def test_one_more_metre_per_second_at_one_burn_misses_the_waypoint(study, tmp_path, capsys):
    """Class 1: +1 m/s radial at one burn of a refined trajectory was "all refined passively safe",
    with a 49.6 km miss in its own table."""
    doc = _one_point(study)
    doc["points"][0]["art_scp"]["controls_mps"][10][0] += 1.0
    rc, out, _ = _verify(tmp_path, capsys, doc)
    assert rc == 1, out
    assert f"{_label(doc)}: terminal miss" in out and "> 10 m" in out, out
    assert "0 of 2 refined" not in out and "1 of 2 refined fail" in out, out


def test_a_burn_above_u_max_fails_without_flying(study, tmp_path, capsys):
    """Class 1: 1e6 m/s at one burn was "safe"; 1e308 was a traceback (overflow in the flight)."""
    for value in (1e6, 1e308, -1e308):
        doc = _one_point(study)
        doc["points"][0]["cvx_scp"]["controls_mps"][3][1] = value
        rc, out, err = _verify(tmp_path, capsys, doc)
        assert rc == 1 and "Traceback" not in err, (out, err)
        assert f"{_label(doc, 'CVX-SCP')}: burn 4 of" in out and "above u_max 7 m/s" in out, out
    rc, out, _ = _verify(tmp_path, capsys, doc, "--json")
    assert rc == 1
    bad = json.loads(out)[1]
    assert not bad["passed"] and any("u_max" in f for f in bad["failures"])
    assert bad["terminal_miss_m"] is None  # not flown


def test_a_velocity_miss_at_the_waypoint_fails(study, tmp_path, capsys):
    """Class 1: −5 m/s along-track at the last burn (the position is on the waypoint) was "safe"."""
    doc = _one_point(study)
    doc["points"][0]["art_scp"]["controls_mps"][-1][1] -= 5.0
    rc, out, _ = _verify(tmp_path, capsys, doc)
    assert rc == 1, out
    assert f"{_label(doc)}: terminal velocity miss" in out and "> 0.01 m/s" in out, out


def test_a_null_dv_does_not_drop_a_trajectory(study, tmp_path, capsys):
    """Class 1: a stored `dv: null` dropped the trajectory from the check, and the file passed."""
    doc = _one_point(study)
    doc["points"][0]["art_scp"]["controls_mps"][10][0] += 1.0
    doc["points"][0]["art_scp"]["dv"] = None
    rc, out, _ = _verify(tmp_path, capsys, doc)
    assert rc == 1, out
    assert f"{_label(doc)}: terminal miss" in out, out
    assert len(verify.read(tmp_path / "tampered.json")) == 2


def test_a_stored_dv_the_controls_do_not_give_fails(study, tmp_path, capsys):
    doc = _one_point(study)
    doc["points"][0]["cvx_scp"]["dv"] = 5.0
    rc, out, _ = _verify(tmp_path, capsys, doc)
    assert rc == 1, out
    assert f"{_label(doc, 'CVX-SCP')}: stored dv 5 m/s" in out, out


def test_a_claim_without_controls_is_malformed(study, tmp_path, capsys):
    doc = _one_point(study)
    del doc["points"][0]["art_scp"]["controls_mps"]
    _malformed(*_verify(tmp_path, capsys, doc)[::2], "ART-SCP", "no controls_mps")
    doc = _one_point(study)
    doc["points"][0]["art_scp"] = None  # best_refined names it
    if doc["points"][0]["best_refined"]["method"] != "art_scp":
        doc["points"][0]["best_refined"]["method"] = "art_scp"
    _malformed(*_verify(tmp_path, capsys, doc)[::2], "best_refined")


def test_the_unrefined_are_reported_but_do_not_count(study, tmp_path, capsys):
    rc, out, _ = _verify(tmp_path, capsys, _one_point(study), "--all")
    assert rc == 0, out
    cvx = next(line for line in out.splitlines() if line.startswith(_label(study, "CVX ")))
    assert "fails (no claim)" in cvx and "passive safety" in cvx, out


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("format", "something-else", ("format",)),
        ("version", "2", ("version '2'",)),
        ("version", 3, ("version 3",)),
        ("version", True, ("version True",)),
        ("version", None, ("version None",)),
    ],
)
def test_another_format_or_version_is_refused(study, tmp_path, capsys, field, value, words):
    """Class 1: `format` and `version` were not checked."""
    doc = _one_point(study)
    if value is None:
        del doc[field]
    else:
        doc[field] = value
    _malformed(*_verify(tmp_path, capsys, doc)[::2], *words)


@pytest.mark.parametrize("value", [35.7, "1.0", True, 35.0, 1, 10**6])
def test_n_steps_must_be_an_integer_horizon(study, tmp_path, capsys, value):
    """Class 6: `n_steps` 35.7, "1.0" and true were accepted."""
    doc = _one_point(study)
    doc["points"][0]["n_steps"] = value
    _malformed(*_verify(tmp_path, capsys, doc)[::2], "n_steps")


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: d["points"][0].update(tof_h=float("nan")), ("tof_h",)),
        (lambda d: d["points"][0].update(tof_h=5.0), ("tof_h",)),
        (
            lambda d: d["points"][0]["art_scp"]["controls_mps"][2].__setitem__(0, "1.0"),
            ("controls",),
        ),
        (lambda d: d["points"][0]["art_scp"]["controls_mps"].pop(), ("controls",)),
        (lambda d: d.update(dt_s="440.8"), ("dt_s",)),
        (lambda d: d.update(initial_roe_m=[0, 1]), ("initial_roe_m",)),
        (lambda d: d["target"].update(e=1.5), ("'e'",)),
        (lambda d: d.update(points=[]), ("points",)),
        (lambda d: d["points"].append(7), ("point 2",)),
        (lambda d: d["points"][0].update(art_scp=[1, 2]), ("art_scp",)),
    ],
)
def test_malformed_studies_are_one_line(study, tmp_path, capsys, edit, words):
    doc = _one_point(study)
    edit(doc)
    _malformed(*_verify(tmp_path, capsys, doc)[::2], *words)


def test_non_finite_controls_are_malformed(study, tmp_path, capsys):
    doc = _one_point(study)
    doc["points"][0]["art_scp"]["controls_mps"][0][0] = 12345.678
    raw = json.dumps(doc).replace("12345.678", "NaN")
    _malformed(*_verify(tmp_path, capsys, None, raw=raw)[::2], "finite")


def test_a_solve_file_is_checked_whatever_its_method(solved, tmp_path, capsys):
    """Class 1: in `solve --json` files `"method": "cvx"` made the verdict (no claim, exit 0)."""
    rc, out, _ = _verify(tmp_path, capsys, solved["scp"])
    assert rc == 0, out
    rc, out, _ = _verify(tmp_path, capsys, solved["cvx"])  # the relaxation: not passively safe
    assert rc == 1 and "cvx: not passively safe" in out, out
    doc = copy.deepcopy(solved["scp"])
    doc["method"] = "cvx"
    doc["controls"][5][0] += 1.0
    rc, out, _ = _verify(tmp_path, capsys, doc)
    assert rc == 1 and "cvx: terminal miss" in out, out


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda p: p["safety"].update(tau_s=0), ("safety",)),
        (lambda p: p["safety"].update(r_koz=-5), ("safety",)),
        (lambda p: p.update(u_max=1e9), ("u_max",)),
        (lambda p: p["uncertainty"].update(delta=0.5), ("uncertainty",)),
        (lambda p: p.update(dt=100.0), ("dt",)),
        (lambda p: p.update(j2=False), ("j2",)),
        (lambda p: p.update(scenario="moon"), ("scenario",)),
        (lambda p: p.update(n_steps=50.5), ("n_steps",)),
    ],
)
def test_a_solve_file_cannot_choose_its_own_parameters(solved, tmp_path, capsys, edit, words):
    """Class 1: `tau_s = 0` or `r_koz = -5` in a solve file decided the verdict; the scenario's
    parameters are the ones checked, and a file that states others is refused."""
    doc = copy.deepcopy(solved["cvx"])
    edit(doc["problem"])
    _malformed(*_verify(tmp_path, capsys, doc)[::2], *words)


def test_every_trajectory_of_the_file_is_read(study, tmp_path):
    """Every point's every method with controls is flown, refined ones counted, whatever else the
    file says (status, converged, stored verdicts)."""
    doc = copy.deepcopy(study)
    for p in doc["points"]:
        for m in ("art_scp", "cvx_scp", "art", "cvx"):
            p[m].update(dv=None, status="skipped", converged=False, violations=None)
            p[m].pop("osculating", None)
        p["best_refined"] = None
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    assert [t.refined for t in verify.read(path)] == [True, True] * 2
    assert [t.refined for t in verify.read(path, everything=True)] == [True, True, False, False] * 2
    assert all(v.passed for v in verify.verify(verify.read(path)))
