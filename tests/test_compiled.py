"""The exported decoding step (ONNX Runtime) against the eager one, its on-disk cache and its fallback."""

import logging
import shutil
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")

from tradespace import scenarios  # noqa: E402
from tradespace.model import checkpoint, compiled  # noqa: E402
from tradespace.model.network import ART, ARTConfig  # noqa: E402
from tradespace.model.rollout import rollout  # noqa: E402
from tradespace.model.tokens import Normalization  # noqa: E402
from tradespace.optimize import solve_cvx  # noqa: E402

TINY = ARTConfig(n_layer=2, n_head=2, n_embd=32, dropout=0.0, attn_dropout=0.0, context=50)


@pytest.fixture(autouse=True)
def _user_cache(tmp_path, monkeypatch):
    """Graphs of in-memory models go to the user cache: keep it inside the test's directory."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))


def _ckpt(obs_dim: int, seed: int = 0, directory=None, sha: str = "") -> checkpoint.Checkpoint:
    """A tiny checkpoint in memory; ``sha``: the weights checksum it claims (as one loaded from disk)."""
    torch.manual_seed(seed)
    net = ART(replace(TINY, obs_dim=obs_dim)).eval()
    norm = Normalization((0.0,) * 6, (1.0,) * 6, (1.0,) * 3, 1.0, TINY.context)
    return checkpoint.Checkpoint(
        net, net.cfg, norm, "elliptic" if obs_dim else "leo", {}, directory, sha
    )


def _decode_all(dec, ckpt, B: int, N: int, seed: int) -> np.ndarray:
    """Decode N steps of random inputs (teacher-forced controls); the normalized u (B, N, 3)."""
    g = np.random.default_rng(seed)
    r = lambda d: g.standard_normal((B, d)).astype(np.float32)  # noqa: E731
    cache = dec.new_cache(B, N * ckpt.config.tokens_per_step)
    out, prev = [], None
    for k in range(N):
        obs = r(ckpt.config.obs_dim) if ckpt.config.obs_dim else None
        out.append(dec.step(cache, k, r(6), r(6), r(2), r(1), obs, prev))
        prev = r(3)
    assert cache.length == N * ckpt.config.tokens_per_step - 1
    return np.stack(out, axis=1)


@pytest.mark.parametrize("obs_dim", [0, 10])
@pytest.mark.parametrize("B", [1, 3, 40])
def test_the_exported_step_gives_the_eager_output_to_float32_rounding(obs_dim, B):
    ckpt = _ckpt(obs_dim)
    fast = compiled.decoder(ckpt, B, backend="onnx")
    assert fast.name == "onnx"
    # 30 steps: the cache grows past its first 64-token block (growth copies the stored tokens)
    u_fast = _decode_all(fast, ckpt, B, 30, seed=B)
    u_eager = _decode_all(compiled.decoder(ckpt, B, backend="eager"), ckpt, B, 30, seed=B)
    np.testing.assert_allclose(u_fast, u_eager, rtol=1e-4, atol=2e-5)
    assert np.abs(u_eager).max() > 0.05  # not a comparison of zeros


def test_a_mixed_horizon_rollout_is_the_same_on_both_backends():
    ckpt = checkpoint.load(checkpoint.shipped("elliptic"))
    problems = [scenarios.sample("elliptic", 1000, i) for i in range(5)]
    assert len({p.n_steps for p in problems}) > 1
    lins = [p.dynamics() for p in problems]
    rtg = np.array([solve_cvx(p, lin).cost for p, lin in zip(problems, lins)])
    fast = rollout(ckpt, problems, rtg, lins, backend="onnx")
    eager = rollout(ckpt, problems, rtg, lins, backend="eager")
    assert (fast.backend, eager.backend) == ("onnx", "eager")
    u_max = max(p.u_max for p in problems)
    np.testing.assert_allclose(fast.controls, eager.controls, rtol=0, atol=1e-5 * u_max)
    np.testing.assert_allclose(fast.dv, eager.dv, rtol=1e-5)
    # auto: the exported step for a small batch (the graphs are already on disk: no export)
    assert rollout(ckpt, problems[:2], rtg[:2], lins[:2]).backend == "onnx"


def test_a_rollout_from_the_cached_graph_never_imports_torch(tmp_path):
    """Loading a checkpoint and decoding with ONNX Runtime from its cached graph needs no torch (its
    import costs seconds); an edited config misses the cache (the key holds it) and is refused
    when its network is built, in one line."""
    import json
    import subprocess
    import sys

    model = tmp_path / "model"
    shutil.copytree(
        checkpoint.shipped("elliptic"), model, ignore=shutil.ignore_patterns(".compiled")
    )
    compiled.prepare(
        checkpoint.load(model), checkpoint.load(model).weights_sha256
    )  # the graphs, exported here
    code = f"""
import sys
import numpy as np
from tradespace import scenarios
from tradespace.model import checkpoint
from tradespace.model.rollout import rollout
ckpt = checkpoint.load({str(model)!r})
p = scenarios.sample("elliptic", 1000, 0)
out = rollout(ckpt, [p], np.array([10.0]))
assert out.backend == "onnx", out.backend
assert "torch" not in sys.modules, "torch was imported"
print("ok", out.dv[0])
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.startswith("ok"), done.stderr[-2000:]
    doc = json.loads((model / "config.json").read_text())
    doc["model"]["n_embd"] = 64  # a valid config on its own, not the weights'
    (model / "config.json").write_text(json.dumps(doc))
    edited = checkpoint.load(model)
    assert compiled.cache_key(edited.weights_sha256, edited.config) != compiled.cache_key(
        edited.weights_sha256, checkpoint.load(checkpoint.shipped("elliptic")).config
    )
    with pytest.raises(
        checkpoint.CheckpointError, match="weights do not match config.json"
    ) as info:
        rollout(edited, [scenarios.sample("elliptic", 1000, 0)], np.array([10.0]))
    assert "\n" not in str(info.value)


def test_graphs_are_cached_next_to_the_checkpoint_and_keyed_by_its_weights(tmp_path):
    model = tmp_path / "model"
    shutil.copytree(checkpoint.shipped("leo"), model, ignore=shutil.ignore_patterns(".compiled"))
    ckpt = checkpoint.load(model)
    first = compiled.prepare(ckpt, ckpt.weights_sha256)
    assert first.exported and all(p.parent == model / ".compiled" for p in first.paths.values())
    again = compiled.prepare(ckpt, ckpt.weights_sha256)
    assert not again.exported and again.paths == first.paths
    other = compiled.prepare(ckpt, "0" * 64)  # other weights: another graph
    assert other.exported and set(other.paths.values()).isdisjoint(first.paths.values())
    assert sorted((model / ".compiled").glob("*.onnx")) == sorted(
        other.paths.values()
    )  # the stale ones went


def test_an_unwritable_checkpoint_directory_uses_the_user_cache(tmp_path):
    ckpt = _ckpt(0, directory=tmp_path / "not-a-dir-file")
    (tmp_path / "not-a-dir-file").write_text("a file where the directory would be")
    built = compiled.prepare(ckpt, "1" * 64)
    assert all(p.is_relative_to(tmp_path / "xdg") for p in built.paths.values())


def test_a_corrupt_cached_graph_is_exported_again(tmp_path):
    model = tmp_path / "model"
    shutil.copytree(checkpoint.shipped("leo"), model, ignore=shutil.ignore_patterns(".compiled"))
    ckpt = checkpoint.load(model)
    built = compiled.prepare(ckpt, ckpt.weights_sha256)
    built.paths["next"].write_bytes(b"not an onnx graph")
    dec = compiled.decoder(checkpoint.load(model), 2, backend="onnx")
    assert dec.name == "onnx"
    assert built.paths["next"].stat().st_size > 1000


def test_a_failing_export_falls_back_to_eager_with_one_logged_line(monkeypatch, caplog):
    def broken(net, variant):
        raise RuntimeError("exporter exploded\nsecond line")

    monkeypatch.setattr(compiled, "export", broken)
    ckpt = _ckpt(0, seed=5, sha="f" * 64)
    with caplog.at_level(logging.WARNING):
        dec = compiled.decoder(ckpt, 2)
    assert dec.name == "eager"
    msgs = [r.getMessage() for r in caplog.records]
    assert len(msgs) == 1 and "exporter exploded second line" in msgs[0] and "\n" not in msgs[0]
    with pytest.raises(RuntimeError):
        compiled.decoder(ckpt, 2, backend="onnx")


def test_auto_picks_eager_for_large_batches_bf16_and_in_memory_networks(monkeypatch):
    ckpt = _ckpt(0, seed=6, sha="e" * 64)
    assert compiled.decoder(ckpt, compiled.ONNX_MAX_BATCH).name == "eager"
    monkeypatch.setattr(compiled, "export", lambda net, variant: pytest.fail("exported"))
    assert (
        compiled.decoder(_ckpt(0, seed=6), 2).name == "eager"
    )  # training's networks: never exported
    assert compiled.decoder(ckpt, 2, precision="bf16").name == "eager"
    with pytest.raises(ValueError, match="CPU in fp32"):
        compiled.decoder(ckpt, 2, backend="onnx", precision="bf16")


def _scale_largest_weight(path, factor: float = 1.5) -> None:
    """Rewrite a graph file with its largest weight matrix scaled (a valid graph, other numbers)."""
    import onnx
    from onnx import numpy_helper

    model = onnx.load(str(path))
    init = max(model.graph.initializer, key=lambda t: int(np.prod(t.dims)))
    scaled = numpy_helper.to_array(init) * np.float32(factor)
    init.CopyFrom(numpy_helper.from_array(scaled, init.name))
    onnx.save(model, str(path))


def _leo_dv(model) -> float:
    p = scenarios.sample("leo", 1000, 0)
    return float(rollout(checkpoint.load(model), [p], np.array([10.0]), backend="onnx").dv[0])


def _one_reexport_line(caplog) -> str:
    msgs = [r.getMessage() for r in caplog.records if r.name == compiled.__name__]
    assert len(msgs) == 1 and "\n" not in msgs[0] and "exporting it again" in msgs[0], msgs
    return msgs[0]


@pytest.mark.parametrize(
    "case", ["scaled", "swapped", "foreign", "forged", "unloadable", "no-manifest"]
)
def test_a_cached_graph_that_fails_its_check_is_exported_again(tmp_path, caplog, case):
    """Each cached graph is checked against the SHA-256 recorded beside it, for this key and
    variant: an edited weight, first/next swapped, another model's entry under this key, a
    manifest rewritten to fit swapped graphs (ONNX Runtime's inputs then differ) or a graph ONNX
    Runtime cannot read (its hash recorded too), or a missing manifest is logged in one line and
    exported again; the Δv is the untampered one, and the next load uses the new entry silently."""
    import json

    model = tmp_path / "model"
    shutil.copytree(checkpoint.shipped("leo"), model, ignore=shutil.ignore_patterns(".compiled"))
    base = _leo_dv(model)
    ckpt = checkpoint.load(model)
    paths = compiled.prepare(ckpt, ckpt.weights_sha256).paths
    manifest = compiled.manifest_path(paths["first"])
    assert json.loads(manifest.read_text())["key"] in paths["first"].name
    if case == "scaled":
        _scale_largest_weight(paths["next"])
    elif case in ("swapped", "forged", "unloadable"):
        first, second = paths["first"].read_bytes(), paths["next"].read_bytes()
        paths["first"].write_bytes(second if case != "unloadable" else b"not a graph")
        paths["next"].write_bytes(first)
        if case != "swapped":
            doc = json.loads(manifest.read_text())
            for v, p in paths.items():
                doc["graphs"][v]["sha256"] = compiled.hashlib.sha256(p.read_bytes()).hexdigest()
            manifest.write_text(json.dumps(doc))
    elif case == "foreign":  # the elliptic model's entry (graphs and manifest) under this key
        other = tmp_path / "other"
        shutil.copytree(
            checkpoint.shipped("elliptic"), other, ignore=shutil.ignore_patterns(".compiled")
        )
        theirs = compiled.prepare(checkpoint.load(other), checkpoint.load(other).weights_sha256)
        for v in paths:
            shutil.copyfile(theirs.paths[v], paths[v])
        shutil.copyfile(compiled.manifest_path(theirs.paths["first"]), manifest)
    else:
        manifest.unlink()
    with caplog.at_level(logging.WARNING):
        assert _leo_dv(model) == base
    assert str(paths["first"].parent) in _one_reexport_line(caplog)
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert _leo_dv(model) == base
        assert not compiled.prepare(ckpt, ckpt.weights_sha256).exported
    assert not [r for r in caplog.records if r.name == compiled.__name__]


def test_a_graph_planted_in_the_user_cache_is_exported_again(caplog):
    """A checkpoint without a writable directory of its own uses the user cache: a graph written
    there under its key (here: the right graph with a weight scaled) fails its check and is
    exported again, so that the step is the network's."""
    ckpt = _ckpt(0, seed=3, sha="c" * 64)
    built = compiled.prepare(ckpt, ckpt.weights_sha256)
    assert all("xdg" in str(p) for p in built.paths.values())
    ref = _decode_all(compiled.decoder(ckpt, 2, backend="onnx"), ckpt, 2, 5, seed=1)
    _scale_largest_weight(built.paths["first"])
    fresh = _ckpt(0, seed=3, sha="c" * 64)
    with caplog.at_level(logging.WARNING):
        dec = compiled.decoder(fresh, 2, backend="onnx")
    _one_reexport_line(caplog)
    np.testing.assert_array_equal(_decode_all(dec, fresh, 2, 5, seed=1), ref)
