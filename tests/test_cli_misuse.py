"""The command line under real misuse: Ctrl-C (twice), SIGTERM, a full disk, a read-only --out,
a closed pipe, JSON that strict parsers read. Each case once broke (hangs, tracebacks, segfaults,
invalid JSON); each test here would have caught it."""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tradespace.atomic import OutputError, atomic_write_bytes
from tradespace.cli import main

CATALOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog" / "odap_3le_2022.txt"


def _children(pid: int) -> set[int]:
    """PIDs whose parent is ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _interrupt(
    args: list[str], signals: list[int], gap_s: float, workers: int = 2
) -> tuple[int, str, set[int]]:
    """Start ``tradespace ARGS`` in its own process group, wait until its workers run, send
    ``signals`` to the whole group ``gap_s`` apart (as a terminal's Ctrl-C does); return the exit
    code, stderr and the worker PIDs that were running."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "tradespace.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 60
    kids: set[int] = set()
    while time.monotonic() < deadline and proc.poll() is None:
        kids = {k for k in _children(proc.pid) if _alive(k)}
        if len(kids) >= workers + 1:  # the spawn tracker and the workers
            break
        time.sleep(0.1)
    time.sleep(2.0)  # the workers are importing and solving now
    kids |= _children(proc.pid)
    assert proc.poll() is None, "finished before it could be interrupted: make the job longer"
    for k, sig in enumerate(signals):
        if k:
            time.sleep(gap_s)
        os.killpg(proc.pid, sig)
    t0 = time.monotonic()
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"still running 20 s after {signals}: the hang is back")
    assert time.monotonic() - t0 < 10
    return proc.returncode, err, kids


def _assert_one_line_stop(err: str, word: str) -> None:
    assert "Traceback" not in err and "Fatal Python error" not in err, err
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert lines[-1].startswith(f"tradespace: {word}"), err
    notes = (
        "tradespace: skipped",
        "tradespace: warning",
    )  # the catalog's notes and the sweep's warnings
    assert all(line.startswith(notes) for line in lines[:-1]), err


def test_two_ctrl_c_end_a_dataset_run_at_once_with_no_orphans(tmp_path):
    out = tmp_path / "ds"
    code, err, kids = _interrupt(
        [
            "dataset",
            "generate",
            "--scenario",
            "leo",
            "--count",
            "200",
            "--out",
            str(out),
            "--workers",
            "2",
            "--shard-size",
            "5",
            "--quiet",
        ],
        [signal.SIGINT, signal.SIGINT],
        gap_s=0.05,
    )
    assert code == 130
    _assert_one_line_stop(err, "interrupted; finished shards are saved")
    time.sleep(0.5)
    assert kids and not [k for k in kids if _alive(k)], "worker processes outlived the command"
    # what it kept is a consistent, resumable dataset, and the lock went with the process
    from tradespace.dataset.store import read_manifest

    manifest = read_manifest(out)
    assert manifest is None or all((out / name).exists() for name in manifest["shards"])
    assert not list(out.glob(".*.tmp"))


@pytest.mark.skipif(not CATALOG.exists(), reason="shared catalog not present")
def test_sigterm_ends_a_sweep_at_once_with_no_orphans(tmp_path):
    code, err, kids = _interrupt(
        [
            "sweep",
            "--catalog",
            str(CATALOG),
            "--limit",
            "400",
            "--count",
            "2",
            "--workers",
            "2",
            "--quiet",
            "--out",
            str(tmp_path / "sw"),
        ],
        [signal.SIGTERM, signal.SIGINT, signal.SIGTERM],
        gap_s=0.01,
    )
    assert code == 143
    _assert_one_line_stop(err, "terminated")
    time.sleep(0.5)
    assert kids and not [k for k in kids if _alive(k)]


def test_a_closed_pipe_is_a_quiet_exit():
    r = subprocess.run(
        f"{sys.executable} -m tradespace.cli drift --json --steps 500 | head -c 10",
        shell=True,
        capture_output=True,
        text=True,
    )
    assert r.stdout == '{"kind": "' and r.stderr == "", r.stderr


def test_json_output_is_strict(capsys):
    """`solve --steps 2` is infeasible: its cost does not exist and must be null, not NaN."""
    assert main(["solve", "--scenario", "leo", "--method", "cvx", "--steps", "2", "--json"]) == 0

    def refuse(constant):
        raise AssertionError(f"{constant} is not JSON")

    out = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert out["status"] == "infeasible" and out["cost"] is None


# ----- files: read-only, full, taken ---------------------------------------------------------------


@pytest.fixture()
def tiny_fs(tmp_path):
    """A 160 KB tmpfs (root only; skipped elsewhere), unmounted afterwards."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=160k", "tmpfs", str(mnt)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_full_disk_stops_a_dataset_run_in_one_line_and_keeps_it_consistent(tiny_fs, capsys):
    out = tiny_fs / "ds"
    code = main(
        [
            "dataset",
            "generate",
            "--scenario",
            "leo",
            "--count",
            "40",
            "--shard-size",
            "1",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "No space left on device" in err and str(out) in err, err
    assert len(err.strip().splitlines()) == 1
    assert not list(out.glob(".*.tmp"))  # nothing half-written is left
    from tradespace.dataset.store import read_manifest

    manifest = read_manifest(out)  # the manifest is whole, and every shard it lists is there
    assert manifest is not None and all((out / name).exists() for name in manifest["shards"])


def test_a_read_only_out_is_refused_before_the_work(tiny_fs, monkeypatch, capsys):
    (tiny_fs / "ro").mkdir()
    subprocess.run(["mount", "-o", "remount,ro", str(tiny_fs)], check=True)
    from tradespace.mission import pareto

    monkeypatch.setattr(
        pareto, "run", lambda *a, **k: pytest.fail("the study ran before --out was checked")
    )
    for out in (tiny_fs / "ro", tiny_fs / "new"):
        assert main(["pareto", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "Read-only file system" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    "command",
    [
        ["pareto", "--out", "{file}"],
        ["pareto", "--out", "{file}/sub"],
        ["dataset", "generate", "--scenario", "leo", "--count", "1", "--out", "{file}"],
        ["train", "--data", "{file}", "--out", "{file}/sub"],
    ],
)
def test_an_impossible_out_is_one_line_before_the_work(tmp_path, monkeypatch, capsys, command):
    from tradespace.mission import pareto

    monkeypatch.setattr(
        pareto, "run", lambda *a, **k: pytest.fail("the study ran before --out was checked")
    )
    file = tmp_path / "a-file"
    file.write_text("not a directory")
    assert main([part.format(file=file) for part in command]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tradespace: error: --out ") and len(err.strip().splitlines()) == 1, err
    assert "File exists" in err or "Not a directory" in err
    assert file.read_text() == "not a directory"


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "report.json"
    target.write_text("old")

    def full(tmp):
        Path(tmp).write_bytes(b"half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    from tradespace.atomic import atomic_write

    with pytest.raises(
        OutputError, match=r"report\.json: cannot write \(No space left on device\)"
    ):
        atomic_write(target, full)
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["report.json"]
    atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new"
