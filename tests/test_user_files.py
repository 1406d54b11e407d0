"""No user data touched: the project never writes through a symbolic link it did not make, never
deletes a file it did not write, and cleans up only its own dead temporary files."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tradespace.atomic import (
    LOCK_NAME,
    OutputError,
    atomic_write,
    atomic_write_text,
    output_directory,
)
from tradespace.cli import main

CATALOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog" / "odap_3le_2022.txt"


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# ----- the lock file ------------------------------------------------------------------------------


@pytest.mark.parametrize("dangling", [False, True])
def test_a_symlinked_lock_file_is_refused_and_its_target_untouched(tmp_path, dangling):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    if not dangling:
        victim.write_text("precious")
    (out / LOCK_NAME).symlink_to(victim)
    with pytest.raises(OutputError, match="symbolic link") as exc:
        with output_directory(out):
            pytest.fail("the directory was taken through a symlinked lock")
    assert "\n" not in str(exc.value)
    assert (victim.read_text() == "precious") if not dangling else not victim.exists()
    assert (out / LOCK_NAME).is_symlink()


def test_a_hard_linked_lock_file_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    os.link(victim, out / LOCK_NAME)
    with pytest.raises(OutputError, match="not a plain file"):
        with output_directory(out):
            pass
    assert victim.read_text() == "precious"


def test_the_cli_refuses_a_symlinked_lock_in_one_line(tmp_path, monkeypatch, capsys):
    from tradespace.mission import pareto

    monkeypatch.setattr(pareto, "run", lambda *a, **k: pytest.fail("the study ran"))
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (out / LOCK_NAME).symlink_to(victim)
    assert main(["pareto", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "symbolic link" in err, err
    assert victim.read_text() == "precious"


# ----- atomic writes ------------------------------------------------------------------------------


def test_an_atomic_write_replaces_a_symlink_instead_of_following_it(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    target = tmp_path / "report.json"
    target.symlink_to(victim)
    atomic_write_text(target, "new")
    assert not target.is_symlink() and target.read_text() == "new"
    assert victim.read_text() == "precious"


def test_the_temporary_file_is_created_exclusively_without_following_links(tmp_path, monkeypatch):
    """A link planted at the temporary name (if it could be guessed) is never opened through."""
    from tradespace import atomic

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    names = iter(["guessed", "guessed", "fresh"])
    monkeypatch.setattr(atomic.secrets, "token_hex", lambda n: next(names))
    planted = tmp_path / f".report.json.{atomic.HOST_TAG}-{os.getpid()}.guessed.tmp"
    planted.symlink_to(victim)
    atomic_write_text(tmp_path / "report.json", "new")
    assert (tmp_path / "report.json").read_text() == "new" and victim.read_text() == "precious"
    assert planted.is_symlink()  # not ours: left as it was


def test_a_temporary_file_swapped_during_the_write_is_refused(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")

    def swap(tmp):
        os.unlink(tmp)
        os.symlink(victim, tmp)
        Path(tmp).write_text("through the link")  # what a careless writer would do

    with pytest.raises(OutputError, match="replaced while it was written"):
        atomic_write(tmp_path / "report.json", swap)
    assert not (tmp_path / "report.json").exists()


def test_stale_temporary_files_of_dead_processes_are_removed_on_the_next_write(tmp_path):
    from tradespace import atomic

    dead, live = _dead_pid(), os.getppid()
    stale = tmp_path / f".pareto_front.png.{atomic.HOST_TAG}-{dead}.0a1b2c3d.tmp"
    running = tmp_path / f".pareto_front.png.{atomic.HOST_TAG}-{live}.0a1b2c3d.tmp"
    other_host = tmp_path / f".pareto_front.png.00000000-{dead}.0a1b2c3d.tmp"
    foreign = tmp_path / ".pareto_front.png.abcdefgh.tmp"  # no owner recorded: not ours to judge
    link = tmp_path / f".x.png.{atomic.HOST_TAG}-{dead}.0a1b2c3d.tmp"
    for f in (stale, running, other_host, foreign):
        f.write_text("half")
    link.symlink_to(tmp_path / "victim")
    atomic_write_text(tmp_path / "pareto_front.png", "png")
    assert not stale.exists()
    assert running.exists() and other_host.exists() and foreign.exists() and link.is_symlink()


def test_a_kill_9_during_a_figure_leaves_nothing_after_the_next_run(tmp_path):
    """A process killed while writing a figure leaves its temporary file; the next run into the
    directory removes it."""
    out = tmp_path / "out"
    code = (
        "import os, signal; from tradespace.atomic import atomic_write\n"
        f"atomic_write({str(out / 'pareto_front.png')!r}, "
        "lambda tmp: (open(tmp, 'w').write('half'), os.kill(os.getpid(), signal.SIGKILL)))\n"
    )
    out.mkdir()
    r = subprocess.run([sys.executable, "-c", code])
    assert r.returncode == -9 and len(list(out.glob(".pareto_front.png.*.tmp"))) == 1
    with output_directory(out):
        pass
    assert not list(out.glob(".*.tmp"))


# ----- sweep: only its own files are removed ------------------------------------------------------


def _fake_sweep(monkeypatch):
    from tradespace.mission import sweep as sweep_mod

    def fake(entries, spec, *a, **k):
        return sweep_mod.SweepResult(spec, [], 0.0, "none")

    def write(name):
        def w(result, *paths):
            Path(paths[-1]).write_text(name)
            return Path(paths[-1])

        return w

    monkeypatch.setattr(sweep_mod, "sweep", fake)
    monkeypatch.setattr(sweep_mod, "validate", lambda *a, **k: [])
    monkeypatch.setattr(sweep_mod, "write_csv", write("csv"))
    monkeypatch.setattr(sweep_mod, "plot", write("png"))
    monkeypatch.setattr(sweep_mod, "write_html", write("html"))


@pytest.mark.skipif(not CATALOG.exists(), reason="shared catalog not present")
def test_sweep_leaves_a_skipped_txt_it_did_not_write(tmp_path, monkeypatch, capsys):
    _fake_sweep(monkeypatch)
    clean = tmp_path / "clean.txt"
    clean.write_text("".join(CATALOG.read_text().splitlines(keepends=True)[:3]))
    dirty = tmp_path / "dirty.txt"
    dirty.write_text(clean.read_text() + "0 BROKEN\n1 nonsense\n2 nonsense\n")
    out = tmp_path / "sw"
    out.mkdir()
    (out / "skipped.txt").write_text("my notes")
    args = ["sweep", "--quiet", "--out", str(out), "--catalog"]
    assert main([*args, str(clean)]) == 0
    assert (out / "skipped.txt").read_text() == "my notes"  # the user's: left alone
    assert "skipped.txt" in capsys.readouterr().err  # and said so
    # a list this sweep wrote is its own: a later clean run removes it
    (out / "skipped.txt").unlink()
    assert main([*args, str(dirty)]) == 0
    assert (out / "skipped.txt").read_text()
    assert main([*args, str(clean)]) == 0
    assert not (out / "skipped.txt").exists()
    # ... unless the user changed it since
    assert main([*args, str(dirty)]) == 0
    (out / "skipped.txt").write_text("edited by hand")
    assert main([*args, str(clean)]) == 0
    assert (out / "skipped.txt").read_text() == "edited by hand"


# ----- pareto --export ----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["file", "symlink"])
def test_pareto_export_into_a_file_is_refused_before_the_work(tmp_path, monkeypatch, capsys, kind):
    from tradespace.mission import pareto

    monkeypatch.setattr(pareto, "run", lambda *a, **k: pytest.fail("the study ran"))
    out = tmp_path / "out"
    out.mkdir()
    if kind == "file":
        (out / "export").write_text("mine")
    else:
        (tmp_path / "elsewhere").mkdir()
        (out / "export").symlink_to(tmp_path / "elsewhere")
    assert main(["pareto", "--export", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tradespace: error: --export") and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    if kind == "file":
        assert (out / "export").read_text() == "mine"
