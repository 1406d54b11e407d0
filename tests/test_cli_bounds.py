"""Every size or count a command takes has a documented limit, refused at parse time in one line
(a typo such as --count 1000000000 never starts an unbounded plan)."""

import subprocess
import sys
import time

import pytest

from tradespace.cli import build_parser, main


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    """A request that is not refused fails at once instead of running."""
    import tradespace.dataset  # noqa: F401

    generate = sys.modules["tradespace.dataset.generate"]

    monkeypatch.setattr(generate, "_generate", lambda *a, **k: pytest.fail("the plan started"))


# (command, option, a value beyond its limit, the limit its help states)
BEYOND = [
    ("dataset generate --scenario leo --out X", "--count", "10000001", "10,000,000"),
    ("dataset generate --scenario leo --out X --count 5", "--shard-size", "100001", "100,000"),
    ("dataset generate --scenario leo --out X --count 5", "--workers", "1025", "1,024"),
    ("dataset generate --scenario leo --out X --count 5", "--seed", str(2**63), "2^63 - 1"),
    ("dataset aggregate --data X --model X --out X", "--workers", "100000", "1,024"),
    ("sweep --catalog X", "--limit", "10000001", "10,000,000"),
    ("sweep --catalog X", "--count", "1001", "1,000"),
    ("sweep --catalog X", "--show", "10000001", "10,000,000"),
    ("sweep --catalog X", "--tof-max", "241", "240"),
    ("sweep --catalog X", "--workers", "5000", "1,024"),
    ("pareto", "--count", "1001", "1,000"),
    ("pareto", "--tof-min", "1e300", "240"),
    ("pareto", "--tof-max", "241", "240"),
    ("pareto", "--export-step", "1e300", "3600"),
    ("pareto", "--export-step", "1e-6", "0.1"),
    ("train --data X --out X", "--max-steps", "100000001", "100,000,000"),
    ("train --data X --out X", "--select-every", "100000001", "100,000,000"),
    ("train --data X --out X", "--lr-decay-from", "100000001", "100,000,000"),
    ("train --data X --out X", "--select-count", "10001", "10,000"),
    ("train --data X --out X", "--seed", str(2**63), "2^63 - 1"),
    ("train --data X --out X", "--lr", "2", "1"),
    ("evaluate --experiment leo", "--count", "10000001", "10,000,000"),
    ("evaluate --experiment leo", "--monte-carlo", "10000001", "10,000,000"),
    ("evaluate --experiment leo", "--nonlinear", "10000001", "10,000,000"),
    ("evaluate --experiment leo", "--mc-samples", "10000001", "10^7"),
    ("evaluate --experiment leo", "--workers", "1025", "1,024"),
    ("evaluate --experiment leo", "--seed", str(2**63), "2^63 - 1"),
    ("solve --scenario leo --method cvx", "--steps", "501", "500"),
    ("solve --scenario leo --method cvx", "--index", str(2**63), "2^63 - 1"),
    ("solve --scenario leo --method cvx", "--seed", str(2**63), "2^63 - 1"),
]


def _help_of(command: str, option: str) -> str:
    parser = build_parser()
    words = command.split()
    sub = parser
    for w in words:
        if w.startswith("-"):
            break
        sub = next(a for a in sub._actions if a.__class__.__name__ == "_SubParsersAction").choices[
            w
        ]
    action = next(a for a in sub._actions if option in a.option_strings)
    return action.help % {"default": action.default} if action.help else ""


@pytest.mark.parametrize("command,option,value,limit", BEYOND)
def test_a_size_beyond_its_limit_is_refused_in_one_line(command, option, value, limit, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([*command.split(), option, value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and option in err, err
    assert "must be" in err
    assert limit in _help_of(command, option), (option, _help_of(command, option))


@pytest.mark.parametrize(
    "command,option,value",
    [
        ("dataset generate --scenario leo --out X", "--count", "0"),
        ("dataset generate --scenario leo --out X --count 5", "--shard-size", "0"),
        ("dataset generate --scenario leo --out X --count 5", "--workers", "0"),
        ("sweep --catalog X", "--limit", "0"),
        ("sweep --catalog X", "--show", "-1"),
        ("pareto", "--count", "0"),
        ("pareto", "--tof-min", "0"),
        ("pareto", "--tof-max", "nan"),
        ("train --data X --out X", "--lr", "-1"),
        ("evaluate --experiment leo", "--monte-carlo", "-1"),
        ("solve --scenario leo --method cvx", "--steps", "1"),
    ],
)
def test_a_size_below_its_limit_is_refused_in_one_line(command, option, value, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([*command.split(), option, value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and option in err, err


def test_a_billion_one_instance_shards_is_refused_at_once(tmp_path):
    """The plan of 10^9 shards grew memory without bound; now it is refused before any work."""
    t0 = time.monotonic()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "tradespace.cli",
            "dataset",
            "generate",
            "--scenario",
            "leo",
            "--count",
            "1000000000",
            "--shard-size",
            "1",
            "--out",
            str(tmp_path / "ds"),
        ],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--count" in r.stderr and time.monotonic() - t0 < 30
    assert not (tmp_path / "ds").exists()


def test_too_many_shards_are_refused_before_the_plan(tmp_path, capsys):
    """Each option within its limit, but together more shards than a dataset holds."""
    code = main(
        [
            "dataset",
            "generate",
            "--scenario",
            "leo",
            "--count",
            "10000000",
            "--shard-size",
            "1",
            "--out",
            str(tmp_path / "ds"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "shards" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "ds").exists()


def test_the_api_refuses_what_the_cli_refuses(tmp_path):
    from tradespace.dataset import generate
    from tradespace.dataset.store import DatasetError

    with pytest.raises(DatasetError, match="shards"):
        generate("leo", 1_000_000_000, tmp_path / "ds", shard_size=1)
    assert not (tmp_path / "ds").exists()


def test_the_shard_limit_is_the_one_the_help_states():
    from tradespace.cli.args import MAX_SHARDS
    from tradespace.dataset.generate import MAX_SHARDS as generate_max

    assert MAX_SHARDS == generate_max
