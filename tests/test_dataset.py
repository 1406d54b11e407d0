"""Dataset generation: resume after interruption or kill, Dask equals local, corrupt/foreign shards
are reported by name, the split rule, and train-only statistics."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tradespace import dataset
from tradespace.dataset.reader import SPLIT_FRACTIONS, load, split_of
from tradespace.dataset.store import DatasetError, read_manifest

COUNT, SHARD = 8, 2
ARGS = dict(scenario="leo", count=COUNT, seed=11, shard_size=SHARD, progress=False)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    dataset.generate(out=out, workers=1, **ARGS)
    return out


def _same_data(a: Path, b: Path):
    for method in ("cvx", "scp"):
        x, y = load(a, method), load(b, method)
        np.testing.assert_array_equal(x.index, y.index)
        np.testing.assert_array_equal(x.states, y.states)
        np.testing.assert_array_equal(x.controls, y.controls)
        np.testing.assert_array_equal(x.violated, y.violated)
        np.testing.assert_array_equal(x.cost, y.cost)
    assert dataset.info(a)["failed"] == dataset.info(b)["failed"]


def test_info_accounts_for_every_instance(clean):
    info = dataset.info(clean)
    assert info["instances"] + sum(info["failed"].values()) == COUNT
    ids = info["instance_ids"]
    assert ids == sorted(set(ids)) and all(0 <= i < COUNT for i in ids)
    assert sum(info["n_steps"].values()) == info["instances"]
    json.dumps(info)
    scp = load(clean, "scp")
    cvx = load(clean, "cvx")
    np.testing.assert_array_equal(scp.index, cvx.index)
    assert np.all(scp.c1 == 0) and np.all(scp.cost >= cvx.cost - 1e-6)
    assert np.all(scp.mask.sum(1) == scp.n_steps) and np.all(scp.states[~scp.mask] == 0)
    assert np.array_equal(cvx.c1, cvx.violated.sum(1))


def test_interrupted_run_resumes_without_loss_or_duplicates(clean, tmp_path):
    out = tmp_path / "ds"

    def stop_after_first(entry):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dataset.generate(out=out, workers=1, on_shard=stop_after_first, **ARGS)
    assert len(read_manifest(out)["shards"]) == 1
    report = dataset.generate(out=out, workers=1, **ARGS)
    assert report.done_shards == report.total_shards == COUNT // SHARD
    _same_data(out, clean)


def test_killed_process_resumes(clean, tmp_path):
    """SIGKILL in the middle of a run: finished shards survive, the rerun completes the rest."""
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "tradespace.cli",
        "dataset",
        "generate",
        "--scenario",
        "leo",
        "--count",
        str(COUNT),
        "--seed",
        "11",
        "--shard-size",
        str(SHARD),
        "--workers",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline:
        m = read_manifest(out) if (out / "manifest.json").exists() else None
        if m and len(m["shards"]) >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(read_manifest(out)["shards"])
    assert 1 <= done <= COUNT // SHARD
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    _same_data(out, clean)
    assert not list(out.glob(".*.tmp"))


def test_unrecorded_complete_shard_is_adopted_and_leftover_temp_is_ignored(clean, tmp_path):
    out = tmp_path / "partial"
    with pytest.raises(KeyboardInterrupt):
        dataset.generate(
            out=out,
            workers=1,
            on_shard=lambda e: (_ for _ in ()).throw(KeyboardInterrupt()),
            **ARGS,
        )
    # a shard written but not yet recorded when the run died, and a half-written temporary file
    name = next(
        n for n in sorted(read_manifest(clean)["shards"]) if n not in read_manifest(out)["shards"]
    )
    (out / name).write_bytes((clean / name).read_bytes())
    (out / ".shard-000003.h5.abc.tmp").write_bytes(b"half a shard")
    report = dataset.generate(out=out, workers=1, **ARGS)
    assert any("adopted" in n for n in report.notes)
    _same_data(out, clean)


def test_corrupt_and_foreign_shards_are_reported_by_name(clean, tmp_path):
    out = tmp_path / "corrupt"
    out.mkdir()
    for f in clean.iterdir():
        (out / f.name).write_bytes(f.read_bytes())
    shard = out / "shard-000001.h5"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(
        DatasetError, match="shard-000001.h5.*corrupt.*rerun `tradespace dataset generate"
    ):
        dataset.info(out)
    # following the advice repairs it: the corrupt file is set aside, the shard solved again
    report = dataset.generate(out=out, workers=1, **ARGS)
    assert any("shard-000001.h5" in n and "corrupt" in n for n in report.notes)
    assert (out / "shard-000001.h5.corrupt").read_bytes() == bytes(data)
    _same_data(out, clean)
    # and so does deleting a shard (what an earlier message advised)
    (out / "shard-000002.h5").unlink()
    with pytest.raises(
        DatasetError, match="shard-000002.h5: listed in the manifest but missing; rerun"
    ):
        dataset.info(out)
    report = dataset.generate(out=out, workers=1, **ARGS)
    assert any("shard-000002.h5" in n and "missing" in n for n in report.notes)
    _same_data(out, clean)
    # a shard from another dataset dropped into a directory is not silently used
    other = tmp_path / "other"
    dataset.generate(out=other, workers=1, **{**ARGS, "seed": 12, "count": 2})
    foreign = tmp_path / "foreign"
    with pytest.raises(KeyboardInterrupt):
        dataset.generate(
            out=foreign,
            workers=1,
            on_shard=lambda e: (_ for _ in ()).throw(KeyboardInterrupt()),
            **ARGS,
        )
    (foreign / "shard-000001.h5").write_bytes((other / "shard-000000.h5").read_bytes())
    with pytest.raises(DatasetError, match="shard-000001.h5.*another dataset"):
        dataset.generate(out=foreign, workers=1, **ARGS)


def test_second_writer_is_refused_and_a_dead_writer_leaves_no_lock(clean, tmp_path):
    """Two runs on one --out used to interleave and corrupt a shard; a crashed one must not block."""
    from tradespace.atomic import OutputError

    out = tmp_path / "shared"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom tradespace.atomic import output_directory\n"
            f"with output_directory({str(out)!r}):\n print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(
            OutputError,
            match=rf"--out {out}: in use by another tradespace process \(pid {holder.pid}\)",
        ):
            dataset.generate(out=out, workers=1, **ARGS)
        assert not (out / "manifest.json").exists()
    finally:
        holder.kill()  # like a crash: no cleanup runs
        holder.wait()
    dataset.generate(out=out, workers=1, **{**ARGS, "count": 2})
    assert len(read_manifest(out)["shards"]) == 1


def test_local_process_pool_equals_serial(clean, tmp_path):
    out = tmp_path / "pool"
    dataset.generate(out=out, workers=2, **ARGS)
    _same_data(out, clean)


def test_dask_local_cluster_equals_local_run(clean, tmp_path):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "dask"
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cl:
        dataset.generate(out=out, scheduler=cl.scheduler_address, **ARGS)
    _same_data(out, clean)


def test_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    from tradespace import parallel

    monkeypatch.setattr(
        parallel, "SCHEDULER_TIMEOUT_S", 1.0
    )  # the wait, not the error, is the default's
    with pytest.raises(DatasetError, match="Dask scheduler"):
        dataset.generate(out=tmp_path / "x", scheduler="tcp://127.0.0.1:9", **ARGS)


def test_split_rule_is_deterministic_and_balanced():
    ids = np.arange(20000)
    s = split_of(3, ids)
    np.testing.assert_array_equal(s, split_of(3, ids))
    for name, frac in zip(("train", "val", "test"), SPLIT_FRACTIONS):
        assert np.mean(s == name) == pytest.approx(frac, abs=0.01)
    assert split_of(3, 17) == s[17]  # scalar form, independent of the other ids
    assert not np.array_equal(s, split_of(4, ids))


def test_statistics_use_the_training_split_only(clean):
    stats = dataset.statistics(clean)
    xs = []
    for method in ("cvx", "scp"):
        tr = load(clean, method, split="train")
        assert set(split_of(11, tr.index)) == {"train"}
        xs.append(tr.states[tr.mask])
    x = np.concatenate(xs)
    np.testing.assert_allclose(stats["state_mean"], x.mean(0))
    np.testing.assert_allclose(stats["state_std"], x.std(0))


def test_cli_info_json_and_errors(clean):
    r = subprocess.run(
        [sys.executable, "-m", "tradespace.cli", "dataset", "info", str(clean), "--json"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0
    out = json.loads(r.stdout)
    assert (
        isinstance(out["instances"], int)
        and isinstance(out["instance_ids"], list)
        and isinstance(out["failed"], dict)
    )
    for args in (
        ["dataset", "info", "/nonexistent-dir"],
        ["dataset", "generate", "--scenario", "leo", "--count", "0", "--out", "/tmp/x"],
    ):
        r = subprocess.run(
            [sys.executable, "-m", "tradespace.cli", *args], capture_output=True, text=True
        )
        assert (
            r.returncode == 2
            and len(r.stderr.strip().splitlines()) == 1
            and "Traceback" not in r.stderr
        )


def test_mean_j2_labels_are_safe_on_the_dense_exact_check_and_never_mixed(clean, tmp_path):
    """Labels solved on mean-j2 are the exact propagation of their controls and have c₁ = 0 on the
    dense mean-j2 check refinement uses (a linear label need not be); a dataset of one fidelity
    refuses to be extended with the other, and an old manifest (no field) reads as linear."""
    from tradespace.optimize.model import Model
    from tradespace.scenarios import Problem

    out = tmp_path / "mj2"
    dataset.generate(out=out, workers=1, fidelity="mean-j2", **{**ARGS, "count": 2})
    assert (
        dataset.info(out)["fidelity"] == "mean-j2" and dataset.info(clean)["fidelity"] == "linear"
    )
    scp = load(out, "scp")
    assert len(scp) >= 1
    for j in range(len(scp)):
        p = Problem.from_json(scp.problem[j])
        n = scp.n_steps[j]
        model = Model.build(p, "mean-j2")
        np.testing.assert_allclose(
            model.exact.propagate(p.x0, scp.controls[j, :n]), scp.states[j, :n], atol=1e-6
        )
        assert model.safety.evaluate(scp.states[j, :n], scp.controls[j, :n]).c1 == 0
    with pytest.raises(DatasetError, match="fidelity"):
        dataset.generate(out=out, workers=1, **{**ARGS, "count": 2})
    manifest = read_manifest(clean)
    assert "fidelity" in manifest
    del manifest["fidelity"]
    from tradespace.dataset.store import manifest_fidelity

    assert manifest_fidelity(manifest) == "linear"
    with pytest.raises(DatasetError, match="unknown fidelity"):
        dataset.generate(out=tmp_path / "x", workers=1, fidelity="exact", **ARGS)


def test_continuous_chief_datasets_store_their_draw_and_are_never_mixed(clean, tmp_path):
    """A dataset of continuous elliptic chiefs holds exactly continuous_chief(seed, index) for each
    instance, says so in its manifest and info, and refuses to be extended as a grid dataset; an old
    manifest (no field) reads as the grid; LEO, with its one chief, refuses the option."""
    from tradespace import scenarios
    from tradespace.dataset.store import manifest_chiefs
    from tradespace.scenarios import Problem

    out = tmp_path / "cont"
    args = {**ARGS, "scenario": "elliptic", "count": 2, "shard_size": 2}
    dataset.generate(out=out, workers=1, chiefs="continuous", **args)
    assert dataset.info(out)["chiefs"] == "continuous" and dataset.info(clean)["chiefs"] == "grid"
    scp = load(out, "scp")
    assert len(scp) >= 1
    for j in range(len(scp)):
        p = Problem.from_json(scp.problem[j])
        want = scenarios.continuous_chief(ARGS["seed"], int(scp.index[j])).as_array()
        np.testing.assert_array_equal(p.chief.as_array(), want)
        assert p.chief.e not in scenarios.ELLIPTIC_CHIEF_GRID.e
    with pytest.raises(DatasetError, match="chiefs"):
        dataset.generate(out=out, workers=1, **args)
    manifest = read_manifest(clean)
    del manifest["chiefs"]
    assert manifest_chiefs(manifest) == "grid"
    with pytest.raises(DatasetError, match="fixed chief"):
        dataset.generate(out=tmp_path / "x", workers=1, chiefs="continuous", **ARGS)


def test_a_trajectory_outside_the_exact_model_counts_every_constrained_step_violated():
    """A CVX solution on a mean-j2 dataset can put the servicer at e < 0, where the exact drift is
    undefined: its label must say unsafe at every constrained step (not crash the generation)."""
    from types import SimpleNamespace

    from tradespace.dataset.generate import _violated

    class Outside:
        steps = np.array([0, 1, 3])

        def evaluate(self, states, controls):
            raise ValueError("servicer elements outside 0 <= e < 1")

    flags = _violated(
        Outside(), SimpleNamespace(states=np.zeros((5, 6)), controls=np.zeros((5, 3)))
    )
    assert flags.tolist() == [True, True, False, True, False]
