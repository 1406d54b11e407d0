"""The export's UTC epochs (mission/epochs.py): leap seconds, the years covered, invalid epochs in
one line, and no ERFA warning."""

import csv

import numpy as np
import pytest

from tradespace.errors import InputError
from tradespace.mission import epochs

pytest.importorskip("oem")
from export_helpers import (  # noqa: E402
    check_oem,
    exported_files,
    refused,
    run_cli,
)


@pytest.fixture(scope="module")
def exported(saved_study):
    return exported_files(saved_study)


def test_an_export_across_a_leap_second(exported, tmp_path, capsys):
    """--epoch 2016-12-31T23:59:05Z: samples 55.1 s apart in SI seconds, one of them 23:59:60.100
    (astropy's UTC); the files parse back to the same SI spacing across the leap second."""
    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    args = ("--tof", f"{tof:.2f}", "--epoch", "2016-12-31T23:59:05Z", "--out", tmp_path / "x")
    rc, _, err = run_cli(capsys, out / "pareto.json", *args)
    assert rc == 0, err
    text = (tmp_path / "x" / "servicer.oem").read_text()
    assert "2016-12-31T23:59:60.100000 " in text
    for stem in ("servicer.oem", "servicer.xml", "target.oem", "target.xml"):
        oem = check_oem(tmp_path / "x" / stem)
        epochs = [s.epoch for seg in oem.segments for s in seg.states]
        steps = np.diff([(t - epochs[0]).sec for t in epochs])
        assert np.all((np.abs(steps - 55.1) < 1e-5) | (np.abs(steps) < 1e-5)), steps
    rows = list(csv.DictReader((tmp_path / "x" / "maneuvers.csv").read_text().splitlines()))
    assert (
        rows[1]["epoch_utc"] == "2017-01-01T00:06:24.800Z"
    )  # 440.8 SI seconds, one of them 23:59:60


def test_a_burn_inside_a_leap_second_is_refused(exported, tmp_path, capsys):
    """A segment boundary (the epoch or a burn) inside 23:59:60: the oem library cannot read a
    START_TIME there; refused in one line before anything is written."""
    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    refused(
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
    refused(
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
            epochs.parse_epoch(epoch)
    assert "\n" not in str(err.value)


def test_valid_epochs_parse_without_warnings():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert epochs.parse_epoch("2016-12-31T23:59:60.5Z").ymdhms[5] == 60.5
        assert epochs.parse_epoch("1960-01-01T00:00:00Z").isot == "1960-01-01T00:00:00.000"
        assert epochs.parse_epoch("2099-12-31T23:59:59.999Z").isot.startswith("2099")
        assert epochs.parse_epoch(" 2026-12-16T00:00:00.000z ").isot == "2026-12-16T00:00:00.000"


def test_a_far_future_export_writes_no_warning(exported, tmp_path, capsys):
    """2090: past the leap-second table (ERFA's 'dubious year'); UTC is extrapolated (no new leap
    second), and nothing is printed on stderr."""
    import warnings

    out, files, doc, plan = exported
    tof = doc["points"][0]["tof_h"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rc, _, err = run_cli(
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
    with epochs.quiet_utc():  # the oem library's reading of 2090 epochs: ERFA's own warning
        check_oem(tmp_path / "x" / "target.oem")
    refused(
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
