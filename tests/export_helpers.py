"""Shared by the export's tests: the session study's exported files, OEM reading and checks, and
`tradespace export` run in-process."""

import csv
import json

import numpy as np
from oem import OrbitEphemerisMessage

from tradespace.mission import export


def exported_files(saved_study):
    """(study directory, its export directory, pareto.json's document, maneuvers.csv's rows) of the
    `pareto --export` study (the saved_study fixture)."""
    out, text = saved_study
    files = out / "export"
    assert "export:" in text and (files / "servicer.oem").exists()
    doc = json.loads((out / "pareto.json").read_text())
    plan = list(csv.DictReader((files / "maneuvers.csv").open()))
    return out, files, doc, plan


def oem_states(path):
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


def exported_choice(out, files) -> export.Choice:
    """The trajectory `pareto --export` chose, as its OEM's COMMENT names it."""
    comment = (files / "servicer.oem").read_text()
    tof = float(comment.split("flight time ")[1].split(" h")[0])
    method = "art-scp" if "ART-SCP" in comment.splitlines()[3] else "cvx-scp"
    return export.choose(out / "pareto.json", tof, method)


def edited(doc, tmp_path, edit, name="pareto.json"):
    """A copy of the study's pareto.json with ``edit`` applied (returns its path)."""
    doc = json.loads(json.dumps(doc))
    edit(doc)
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def run_cli(capsys, *args):
    """(exit code, stdout, stderr) of `tradespace export ...`."""
    from tradespace.cli import main

    rc = main(["export", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def refused(capsys, match, *args):
    """The stderr line of `tradespace export ...` refused with exit code 2, one line containing ``match``."""
    try:
        rc, _, err = run_cli(capsys, *args)
    except SystemExit as exc:  # argparse: the option's own bounds
        rc, err = exc.code, capsys.readouterr().err
        err = err.strip().splitlines()[-1]
        err = "tradespace: error:" + err.split("error:", 1)[1] if "error:" in err else err
    assert rc == 2 and err.startswith("tradespace: error:") and len(err.splitlines()) == 1, err
    assert match in err, err
    return err


def check_kvn(path):
    """Every line of a KVN file: printable ASCII, at most 254 characters (CCSDS 502.0-B-2)."""
    for line in path.read_bytes().decode("ascii").splitlines():
        assert len(line) <= 254 and all(" " <= c <= "~" for c in line), line


def check_oem(path):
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
