"""benchmarks/train_paper_gpu.py, the prepared GPU run of the paper-size model, end to end on the
CPU at toy size: a GPU session has 15 minutes, so its script must work the first time."""

from __future__ import annotations

import importlib.util
import json
import tarfile
from pathlib import Path

import pytest

from tradespace import dataset
from tradespace.model import checkpoint

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "train_paper_gpu.py"


@pytest.fixture(scope="module")
def gpu_script():
    spec = importlib.util.spec_from_file_location("train_paper_gpu", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def four_shards(tmp_path_factory):
    out = tmp_path_factory.mktemp("gpu-data")
    dataset.generate("leo", 8, out, seed=21, shard_size=2, workers=1, progress=False)
    return out


def test_pack_keeps_the_first_shards_that_fit(gpu_script, four_shards, tmp_path):
    full = tmp_path / "full.tar.xz"
    assert gpu_script.main(["pack", "--data", str(four_shards), "--out", str(full)]) == 0
    limit_mib = 0.6 * full.stat().st_size / 2**20
    small = tmp_path / "small.tar.xz"
    assert (
        gpu_script.main(
            ["pack", "--data", str(four_shards), "--out", str(small), "--max-mib", str(limit_mib)]
        )
        == 0
    )
    assert small.stat().st_size <= limit_mib * 2**20
    with tarfile.open(small, "r:xz") as tar:
        names = tar.getnames()
        manifest = json.load(tar.extractfile("pack/manifest.json"))
    shards = sorted(n.split("/")[-1] for n in names if n.endswith(".h5"))
    assert 1 <= len(shards) < 4 and shards == sorted(manifest["shards"])
    starts = sorted(v["start"] for v in manifest["shards"].values())
    assert starts == list(range(0, 2 * len(shards), 2))  # the first ones, by instance index


def test_train_then_unpack_gives_the_trained_checkpoint(
    gpu_script, four_shards, tmp_path, monkeypatch
):
    pack = tmp_path / "pack.tar.xz"
    gpu_script.main(["pack", "--data", str(four_shards), "--out", str(pack)])
    monkeypatch.setattr(gpu_script, "PART_BYTES", 2**20)  # the small model's 2.4 MB in three parts
    files = tmp_path / "returned"
    assert (
        gpu_script.main(
            [
                "train",
                "--pack",
                str(pack),
                "--out",
                str(files),
                "--device",
                "cpu",
                "--preset",
                "cpu",
                "--calibration-steps",
                "2",
                "--budget-s",
                "1e6",
                "--max-epochs",
                "3",
                "--quiet",
            ]
        )
        == 0
    )
    run = json.loads((files / "run.json").read_text())
    parts = sorted(files.glob("model.safetensors.part*"))
    assert len(parts) == 3 and all(p.stat().st_size <= 2**20 for p in parts)
    assert run["steps"] == int(
        3 * run["train_sequences"] / min(128, run["train_sequences"])
    )  # the epoch cap
    assert run["kept"]["step"] <= run["steps"] and run["calibration_step_s"] > 0
    ck_dir = tmp_path / "ck"
    assert gpu_script.main(["unpack", "--files", str(files), "--out", str(ck_dir)]) == 0
    ck = checkpoint.load(ck_dir)
    assert ck.meta["steps"] == run["kept"]["step"] and ck.scenario == "leo"
    # a damaged part is caught by the SHA-256 that config.json records
    blob = bytearray(parts[1].read_bytes())
    blob[100] ^= 0xFF
    parts[1].write_bytes(bytes(blob))
    with pytest.raises(SystemExit, match="do not join"):
        gpu_script.main(["unpack", "--files", str(files), "--out", str(tmp_path / "ck2")])
    assert not (tmp_path / "ck2").exists()  # nothing written
    parts[2].unlink()
    with pytest.raises(SystemExit, match="do not join"):
        gpu_script.main(["unpack", "--files", str(files), "--out", str(tmp_path / "ck3")])
