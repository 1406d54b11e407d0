"""The command line: help, version, one-line errors with exit code 2, and the README/CI contract."""

import json
import pathlib
import re
import subprocess
import sys

import pytest

from tradespace import __version__
from tradespace.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "tradespace.cli", *args], capture_output=True, text=True
    )


def test_version_and_help():
    r = run("--version")
    assert r.returncode == 0 and __version__ in r.stdout
    r = run("--help")
    assert r.returncode == 0 and "drift" in r.stdout
    r = run("drift", "--help")
    assert r.returncode == 0 and "km" in r.stdout and "m/s" in r.stdout


@pytest.mark.parametrize(
    "args,needle",
    [
        (["drift", "--chief", "7000,1.2,50,0,0,0"], "'e'"),
        (["drift", "--chief=-7000,0.01,50,0,0,0"], "'a'"),
        (["drift", "--chief", "7000,0.01,200,0,0,0"], "'i'"),
        (["drift", "--chief", "7000,0.01,50,0,0"], "expected 6"),
        (["drift", "--chief", "7000,nan,50,0,0,0"], "finite"),
        (["drift", "--dt", "abc"], "--dt"),
        (["drift", "--steps", "0"], "--steps"),
        (["drift", "--initial-rtn", "1,2,x,4,5,6"], "not a list of numbers"),
        (["drift", "--kind", "cartesian"], "invalid choice"),
        (["frobnicate"], "invalid choice"),
        # physically impossible orbits are refused up front, --force or not, with no warnings before
        (["drift", "--chief", "7000,0.001,0,0,0,0"], "equatorial"),
        (
            ["pareto", "--target", "7000,0.1,50,0,0,0", "--force"],
            "perigee altitude a(1-e) - R_E = -78 km",
        ),
        (["pareto", "--target", "6500,0.34,50,0,0,0"], "below the Earth's surface"),
        (["pareto", "--target", "3000,0,50,0,0,0", "--force"], "perigee"),
        (["pareto", "--target", "1e300,0.1,50,0,0,0"], "apogee"),
    ],
)
def test_user_errors_are_one_line_exit_2(args, needle):
    r = run(*args)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_drift_json_is_consistent(capsys):
    assert main(["drift", "--steps", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["t_s"]) == 10 and len(out["rtn"][0]) == 6
    # Starts where it was asked to (exact map to ROE, first-order map back): within metres of -4 km, -17.5 km.
    assert abs(out["rtn"][0][0] + 4000) < 50 and abs(out["rtn"][0][1] + 17500) < 50


def test_readme_test_command_is_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    cmd = re.search(r'TEST_CMD="(.+)"', ci).group(1)
    assert cmd in (ROOT / "README.md").read_text()


def test_solve_json_fields(capsys):
    assert main(["solve", "--scenario", "leo", "--index", "2", "--method", "scp", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "scenario",
        "method",
        "status",
        "converged",
        "cost",
        "iterations",
        "runtime_s",
        "violations",
        "states",
        "controls",
    ):
        assert key in out
    assert out["method"] == "scp" and out["converged"] is True and out["violations"] == 0
    assert len(out["states"]) == out["n_steps"] and len(out["controls"][0]) == 3


def test_solve_summary_is_readable(capsys):
    assert (
        main(
            ["solve", "--scenario", "elliptic", "--index", "0", "--method", "cvx", "--steps", "35"]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "N = 35" in text and "m/s" in text and "violations c1 =" in text


@pytest.mark.parametrize(
    "args,needle",
    [
        (["solve", "--scenario", "geo", "--method", "cvx"], "invalid choice"),
        (["solve", "--scenario", "leo", "--method", "magic"], "invalid choice"),
        (
            ["solve", "--scenario", "leo", "--method", "art", "--model", "/nonexistent"],
            "no such checkpoint",
        ),
        (["solve", "--scenario", "leo", "--method", "cvx", "--seed", "-3"], "--seed"),
        (["solve", "--scenario", "leo", "--method", "cvx", "--steps", "1"], "--steps"),
        (
            ["solve", "--scenario", "leo", "--method", "scp", "--steps", "1000000"],
            "between 2 and 500",
        ),
        (["solve", "--scenario", "leo", "--method", "cvx", "--index", "x"], "--index"),
        (["solve", "--scenario", "leo"], "--method"),
    ],
)
def test_solve_bad_options(args, needle):
    r = run(*args)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr


SHIPPED = ROOT / "models"


@pytest.mark.parametrize("scenario", ["leo", "elliptic"])
def test_solve_with_the_shipped_model(scenario, capsys):
    if not (SHIPPED / scenario / "model.safetensors").exists():
        pytest.skip("no shipped model")
    assert (
        main(
            [
                "solve",
                "--scenario",
                scenario,
                "--index",
                "3",
                "--seed",
                "1000",
                "--method",
                "art-scp",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert (
        out["method"] == "art-scp"
        and out["iterations"] >= 1
        and len(out["controls"]) == out["n_steps"]
    )
    other = "elliptic" if scenario == "leo" else "leo"
    r = run("solve", "--scenario", other, "--method", "art", "--model", str(SHIPPED / scenario))
    assert r.returncode == 2 and "scenario" in r.stderr
