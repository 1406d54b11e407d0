"""ART: padding, causality, KV cache, overfitting a tiny dataset, checkpoints, resume, rollout."""

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from tradespace import dataset, scenarios  # noqa: E402
from tradespace.dynamics import stack  # noqa: E402
from tradespace.errors import InputError  # noqa: E402
from tradespace.model import checkpoint  # noqa: E402
from tradespace.model.network import ART, ARTConfig  # noqa: E402
from tradespace.model.rollout import rollout  # noqa: E402
from tradespace.model.tokens import drift_to_end, tokenize, zero_effort_miss  # noqa: E402
from tradespace.model.train import TRAIN_PRESETS, drift_maps, epoch_order, evaluate, prepare, train  # noqa: E402
from tradespace.optimize import solve_cvx  # noqa: E402

TINY = ARTConfig(n_layer=2, n_head=2, n_embd=32, dropout=0.0, attn_dropout=0.0, context=50)


def _inputs(B, N, obs_dim=0, seed=0):
    g = torch.Generator().manual_seed(seed)
    r = lambda d: torch.randn(B, N, d, generator=g)  # noqa: E731
    return dict(
        goal=r(6), state=r(6), rtg=r(2), ctg=r(1), obs=r(obs_dim) if obs_dim else None, control=r(3)
    )


@pytest.mark.parametrize("obs_dim", [0, 10])
def test_padded_batch_equals_each_alone(obs_dim):
    torch.manual_seed(0)
    model = ART(replace(TINY, obs_dim=obs_dim)).eval()
    full = _inputs(3, 20, obs_dim)
    lengths = [20, 13, 7]
    batch = {k: (None if v is None else v.clone()) for k, v in full.items()}
    for b, n in enumerate(lengths):  # garbage in the padding must not matter
        for v in batch.values():
            if v is not None:
                v[b, n:] = 1e3
    u_b, x_b = model(**batch)
    for b, n in enumerate(lengths):
        alone = {k: (None if v is None else v[b : b + 1, :n]) for k, v in full.items()}
        u_a, x_a = model(**alone)
        torch.testing.assert_close(u_b[b, :n], u_a[0], rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(x_b[b, :n], x_a[0], rtol=1e-5, atol=1e-5)


def test_causality_later_tokens_never_change_earlier_predictions():
    torch.manual_seed(1)
    model = ART(TINY).eval()
    inp = _inputs(2, 15)
    u0, x0 = model(**inp)
    k = 9
    for name in ("goal", "state", "rtg", "ctg", "control"):
        mod = {n: v.clone() for n, v in inp.items() if v is not None}
        mod["obs"] = None
        mod[name][:, k:] += 5.0
        u1, x1 = model(**mod)
        torch.testing.assert_close(u1[:, :k], u0[:, :k])
        # the control at step k is predicted before u_k is seen
        if name == "control":
            torch.testing.assert_close(u1[:, k], u0[:, k])
            torch.testing.assert_close(x1[:, :k], x0[:, :k])
        else:
            assert not torch.allclose(u1[:, k], u0[:, k])


def test_kv_cache_decoding_equals_the_full_pass():
    torch.manual_seed(2)
    model = ART(replace(TINY, obs_dim=10)).eval()
    inp = _inputs(3, 12, 10)
    u_full, _ = model(**inp)
    cache = model.new_cache(3)
    for k in range(12):
        u_k = model.decode(
            cache,
            k,
            inp["goal"][:, k],
            inp["state"][:, k],
            inp["rtg"][:, k],
            inp["ctg"][:, k],
            inp["obs"][:, k],
            None if k == 0 else inp["control"][:, k - 1],
        )
        torch.testing.assert_close(u_k, u_full[:, k], rtol=1e-5, atol=1e-5)
    assert cache.length == 12 * 6 - 1


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny-data")
    dataset.generate("leo", 6, out, seed=21, shard_size=3, workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def tiny_model(tiny_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny-model")
    cfg = replace(
        TRAIN_PRESETS["cpu"],
        lr=3e-3,
        batch_size=8,
        warmup_steps=0,
        eval_every=50,
        checkpoint_every=100,
    )
    res = train(tiny_data, out, max_steps=400, progress=False, model_config=TINY, train_config=cfg)
    return out, res


def test_an_epoch_leaves_out_a_random_remainder_not_the_longest_horizons():
    """Whole batches of similar horizons, each sequence at most once per epoch, and over a few
    epochs every sequence is trained on, the longest included (the remainder was once cut after the
    sort by horizon, so a small dataset's longest sequences were never seen)."""
    rng = np.random.default_rng(0)
    lengths = np.array([30] * 8 + [50] * 4)
    seen = set()
    for _ in range(10):
        order = epoch_order(rng, lengths, 8)
        assert len(order) == 8 and len(set(order.tolist())) == 8
        seen |= set(order.tolist())
    assert seen == set(range(12))
    big = rng.integers(30, 51, size=5000)
    order = epoch_order(rng, big, 32).reshape(-1, 32)
    assert order.shape == (156, 32) and len(np.unique(order)) == 156 * 32
    assert np.median(np.ptp(big[order], axis=1)) <= 2  # batches of similar horizons (less padding)


def test_tiny_dataset_is_overfit(tiny_model, tiny_data):
    out, res = tiny_model
    ckpt = checkpoint.load(out)
    final = evaluate(ckpt.net, prepare(tiny_data, ckpt.config).train, "cpu")
    hist = json.loads((out / "history.json").read_text())
    assert hist[0]["train"] > 50 * final
    assert (
        final < 0.08
    )  # measured 0.036-0.062 as the tiny dataset's SCP solutions move at the 1e-5 level
    assert (out / "loss.png").stat().st_size > 1000


def test_closed_loop_selection_keeps_the_best_scoring_network_and_resumes_with_it(
    tiny_data, tmp_path
):
    """The checkpoint holds the network of the lowest selector score, not the last one; resume.pt the
    latest; a resumed run keeps comparing against the best so far."""
    scores = {50: 0.5, 100: 0.2, 150: 0.9, 200: 0.3}
    seen = {}

    def selector(ck):
        step = 50 * (len(seen) + 1)
        seen[step] = {k: v.detach().clone() for k, v in ck.net.state_dict().items()}
        assert not ck.net.training  # scored in eval mode (no dropout in the rollout)
        return {"score": scores[step], "art_scp_success": 1.0}

    cfg = replace(
        TRAIN_PRESETS["cpu"],
        lr=3e-3,
        batch_size=8,
        warmup_steps=0,
        eval_every=50,
        checkpoint_every=50,
    )
    out = tmp_path / "m"
    res = train(
        tiny_data,
        out,
        max_steps=150,
        progress=False,
        model_config=TINY,
        train_config=cfg,
        select_every=50,
        selector=selector,
    )
    assert res.selection["step"] == 100 and res.selection["score"] == 0.2
    doc = json.loads((out / "config.json").read_text())
    assert doc["selection"]["step"] == 100 and doc["steps"] == 100
    for k, v in checkpoint.load(out).net.state_dict().items():
        torch.testing.assert_close(v, seen[100][k], rtol=0, atol=0)
    hist = json.loads((out / "history.json").read_text())
    assert [h["select"]["score"] for h in hist if "select" in h] == [0.5, 0.2, 0.9]
    res2 = train(
        tiny_data,
        out,
        max_steps=200,
        progress=False,
        model_config=TINY,
        train_config=cfg,
        resume=True,
        select_every=50,
        selector=selector,
    )
    assert res2.selection["step"] == 100  # 0.3 at step 200 does not beat 0.2 at step 100
    assert json.loads((out / "config.json").read_text())["selection"]["step"] == 100
    with pytest.raises(ValueError, match="selector"):
        train(
            tiny_data,
            tmp_path / "other",
            max_steps=10,
            progress=False,
            model_config=TINY,
            select_every=5,
        )


def test_checkpoint_round_trip_gives_identical_outputs(tiny_model):
    out, _ = tiny_model
    a, b = checkpoint.load(out), checkpoint.load(out)
    inp = _inputs(2, 10)
    ua, xa = a.net(**inp)
    ub, xb = b.net(**inp)
    assert torch.equal(ua, ub) and torch.equal(xa, xb)
    assert a.scenario == "leo" and a.meta["data"]["manifest_hash"] == dataset.manifest_hash(
        a.meta["data"]["dir"]
    )


def test_bad_checkpoints_give_clear_errors(tiny_model, tmp_path):
    out, _ = tiny_model
    with pytest.raises(checkpoint.CheckpointError, match="no such checkpoint"):
        checkpoint.load(tmp_path / "nothing")
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in ("model.safetensors", "config.json"):
        (bad / f).write_bytes((out / f).read_bytes())
    cfg = json.loads((bad / "config.json").read_text())
    cfg["model"]["n_embd"] = 64
    (bad / "config.json").write_text(json.dumps(cfg))
    loaded = checkpoint.load(
        bad
    )  # the config is valid on its own; the weights are checked against it
    with pytest.raises(
        checkpoint.CheckpointError, match="do not match"
    ):  # ... when the network is built
        loaded.net
    cfg["model"]["n_embd"] = 32
    cfg["version"] = 99
    (bad / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(checkpoint.CheckpointError, match="version 99"):
        checkpoint.load(bad)
    cfg["version"] = 1
    (bad / "model.safetensors").write_bytes((out / "model.safetensors").read_bytes()[:1000])
    cfg["weights_sha256"] = checkpoint.file_sha256(
        bad / "model.safetensors"
    )  # past the checksum, to the parser
    (bad / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(checkpoint.CheckpointError, match="unreadable weights"):
        checkpoint.load(bad)
    (bad / "config.json").write_text("{not json")
    with pytest.raises(checkpoint.CheckpointError, match="unreadable"):
        checkpoint.load(bad)


SHIPPED_ELLIPTIC = Path(__file__).resolve().parents[1] / "models" / "elliptic"


@pytest.fixture
def shipped_copy(tmp_path):
    """A copy of the shipped elliptic checkpoint, free to damage."""
    if not (SHIPPED_ELLIPTIC / "model.safetensors").exists():
        pytest.skip("no shipped model")
    import shutil

    return Path(shutil.copytree(SHIPPED_ELLIPTIC, tmp_path / "elliptic"))


def _one_line_error(directory, match):
    """checkpoint.load(directory) raises a one-line CheckpointError matching ``match``; its message."""
    with pytest.raises(checkpoint.CheckpointError, match=match) as info:
        checkpoint.load(directory)
    message = str(info.value)
    assert "\n" not in message and str(directory) in message
    return message


def test_a_flipped_byte_in_the_weights_is_refused(shipped_copy):
    checkpoint.load(shipped_copy, scenario="elliptic")  # the untouched copy loads
    weights = shipped_copy / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= (
        0x01  # inside a tensor: safetensors itself would read it without complaint
    )
    weights.write_bytes(bytes(data))
    message = _one_line_error(shipped_copy, "checksum does not match config.json")
    assert message.startswith(str(weights)) and "restore the file or retrain" in message


def test_a_config_without_the_weights_checksum_is_refused(shipped_copy):
    cfg = json.loads((shipped_copy / "config.json").read_text())
    del cfg["weights_sha256"]
    (shipped_copy / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    _one_line_error(shipped_copy, "no weights_sha256 .*predates weight checksums")


def test_save_records_the_checksum_of_the_written_weights(shipped_copy, tmp_path):
    ckpt = checkpoint.load(shipped_copy)
    out = tmp_path / "resaved"
    checkpoint.save(
        out, ckpt.net, ckpt.norm, ckpt.scenario, {**ckpt.meta, "weights_sha256": "0" * 64}
    )
    doc = json.loads((out / "config.json").read_text())
    assert doc["weights_sha256"] == checkpoint.file_sha256(
        out / "model.safetensors"
    )  # not the stale one in meta
    again = checkpoint.load(out)
    assert again.config == ckpt.config and again.norm == ckpt.norm and again.meta == ckpt.meta
    a, b = ckpt.net.state_dict(), again.net.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    # and the shipped checkpoints record the checksum of their own weights
    for scenario in ("leo", "elliptic"):
        shipped = SHIPPED_ELLIPTIC.parent / scenario
        recorded = json.loads((shipped / "config.json").read_text())["weights_sha256"]
        assert recorded == checkpoint.file_sha256(shipped / "model.safetensors")


def test_weights_holding_nan_are_refused(shipped_copy, tmp_path):
    ckpt = checkpoint.load(shipped_copy)
    with torch.no_grad():
        ckpt.net.head_control.bias[1] = float("nan")  # as a diverged training run would save them
    checkpoint.save(tmp_path / "nan", ckpt.net, ckpt.norm, ckpt.scenario, ckpt.meta)
    _one_line_error(tmp_path / "nan", "tensor head_control.bias holds NaN or infinite values")


MALFORMED = [  # (section, field, value, what the message must say)
    ("model", "n_layer", "three", r"model\.n_layer = 'three': must be an integer >= 1"),
    ("model", "n_layer", True, r"model\.n_layer = True: must be an integer"),
    ("model", "n_embd", 128.5, r"model\.n_embd = 128\.5: must be an integer"),
    ("model", "context", -1, r"model\.context = -1: must be an integer >= 1"),
    ("model", "n_head", 3, r"model\.n_head = 3: must divide model\.n_embd = 128"),
    ("model", "n_head", 0, r"model\.n_head = 0: must be an integer >= 1"),
    ("model", "dropout", 1.0, r"model\.dropout = 1\.0: must be a number in \[0, 1\)"),
    (
        "model",
        "attn_dropout",
        float("nan"),
        r"model\.attn_dropout = nan: must be a number in \[0, 1\)",
    ),
    ("model", "state_dim", 7, r"model\.state_dim = 7: must be 6"),
    ("model", "obs_dim", 5, r"model\.obs_dim = 5: must be 0 or 10"),
    ("model", "obs_dim", 0, r"model\.obs_dim = 0: must be 10 for the elliptic scenario"),
    ("model", "zem", "yes", r"model\.zem = 'yes': must be true or false"),
    ("model", "zem", True, r"model\.obs_dim = 10: must be 6 or 16"),
    ("model", "colour", "blue", r"unknown model config fields: \['colour'\]"),
    (
        "normalization",
        "state_std",
        "abc",
        r"normalization\.state_std = 'abc': must be a list of 6 numbers",
    ),
    (
        "normalization",
        "state_std",
        [0.0] * 6,
        r"normalization\.state_std = .*every entry must be > 0",
    ),
    (
        "normalization",
        "state_mean",
        [1.0] * 5,
        r"normalization\.state_mean = .*must be a list of 6 numbers",
    ),
    (
        "normalization",
        "control_std",
        [1.0, float("inf"), 1.0],
        r"normalization\.control_std = .*must be finite",
    ),
    (
        "normalization",
        "dv_scale",
        float("nan"),
        r"normalization\.dv_scale = nan: must be a finite number > 0",
    ),
    (
        "normalization",
        "dv_scale",
        "8.9",
        r"normalization\.dv_scale = '8\.9': must be a finite number > 0",
    ),
    (
        "normalization",
        "context",
        49,
        r"normalization\.context = 49: must equal model\.context = 50",
    ),
    ("normalization", "context", 0, r"normalization\.context = 0: must be an integer >= 1"),
    (None, "scenario", "mars", r"scenario = 'mars': must be one of leo, elliptic"),
    (None, "weights_sha256", "abc", r"weights_sha256 = 'abc': must be 64 lowercase hex digits"),
]


@pytest.mark.parametrize(
    "section,field,value,needle",
    MALFORMED,
    ids=[f"{s or 'top'}.{f}={v!r}" for s, f, v, _ in MALFORMED],
)
def test_a_malformed_config_is_refused_in_one_line_naming_the_field(
    shipped_copy, section, field, value, needle
):
    cfg = json.loads((shipped_copy / "config.json").read_text())
    (cfg if section is None else cfg[section])[field] = value
    (shipped_copy / "config.json").write_text(
        json.dumps(cfg, indent=1) + "\n"
    )  # json.dumps writes NaN as NaN
    message = _one_line_error(shipped_copy, needle)
    assert message.startswith(f"{shipped_copy / 'config.json'}: malformed (")


def test_a_missing_config_field_is_refused(shipped_copy):
    cfg = json.loads((shipped_copy / "config.json").read_text())
    del cfg["model"]["context"]
    del cfg["normalization"]["dv_scale"]
    (shipped_copy / "config.json").write_text(json.dumps(cfg))
    _one_line_error(shipped_copy, r"malformed \(missing model config fields: \['context'\]\)")
    cfg["model"]["context"] = 50
    (shipped_copy / "config.json").write_text(json.dumps(cfg))
    _one_line_error(shipped_copy, r"malformed \(missing normalization fields: \['dv_scale'\]\)")
    del cfg["normalization"]
    (shipped_copy / "config.json").write_text(json.dumps(cfg))
    _one_line_error(shipped_copy, r"malformed \(missing 'normalization'\)")
    (shipped_copy / "config.json").write_text("[1, 2]")
    _one_line_error(shipped_copy, "not a tradespace ART checkpoint")
    (shipped_copy / "config.json").write_bytes(b"\xff\xfe{")
    _one_line_error(shipped_copy, "unreadable")


@pytest.mark.parametrize("damage", ["zero state_std", "flipped byte"])
def test_solve_with_a_damaged_model_is_a_one_line_error(shipped_copy, capsys, damage):
    from tradespace.cli import main

    if damage == "flipped byte":
        weights = shipped_copy / "model.safetensors"
        data = bytearray(weights.read_bytes())
        data[-1000] ^= 0x80
        weights.write_bytes(bytes(data))
    else:
        cfg = json.loads((shipped_copy / "config.json").read_text())
        cfg["normalization"]["state_std"] = [0.0] * 6
        (shipped_copy / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    assert (
        main(["solve", "--scenario", "elliptic", "--method", "art", "--model", str(shipped_copy)])
        == 2
    )
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tradespace: error:"), captured.err
    assert ("checksum" if damage == "flipped byte" else "state_std") in lines[0]
    assert "cost" not in captured.out


def test_resume_after_interruption_matches_an_uninterrupted_run(tiny_data, tmp_path):
    cfg = replace(
        TRAIN_PRESETS["cpu"], batch_size=4, warmup_steps=5, eval_every=10, checkpoint_every=10
    )
    kw = dict(progress=False, model_config=replace(TINY, dropout=0.1), train_config=cfg)
    straight = tmp_path / "straight"
    train(tiny_data, straight, max_steps=30, **kw)
    resumed = tmp_path / "resumed"
    train(tiny_data, resumed, max_steps=20, **kw)  # as if killed after the step-20 checkpoint
    with pytest.raises(ValueError, match="--resume"):
        train(tiny_data, resumed, max_steps=30, **kw)
    train(tiny_data, resumed, max_steps=30, resume=True, **kw)
    a, b = checkpoint.load(straight).net.state_dict(), checkpoint.load(resumed).net.state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-6, atol=1e-7)
    ha = json.loads((straight / "history.json").read_text())
    hb = json.loads((resumed / "history.json").read_text())
    assert [h["step"] for h in ha] == [h["step"] for h in hb]
    np.testing.assert_allclose([h["train"] for h in ha], [h["train"] for h in hb], rtol=1e-5)


def test_rollout_is_dynamically_feasible_closes_the_terminal_and_batches(tiny_model):
    out, _ = tiny_model
    ckpt = checkpoint.load(out)
    problems = [scenarios.sample("leo", 21, i) for i in (0, 1)] + [
        scenarios.sample("leo", 5, 3, n_steps=30)
    ]
    rtg0 = np.array([solve_cvx(p).cost for p in problems])
    res = rollout(ckpt, problems, rtg0)
    for b, p in enumerate(problems):
        lin = p.dynamics()
        n = p.n_steps
        x, u = res.states[b, :n], res.controls[b, :n]
        for k in range(n - 1):
            np.testing.assert_allclose(x[k + 1], lin.stm[k] @ (x[k] + lin.cim[k] @ u[k]), atol=1e-6)
        np.testing.assert_allclose(x[-1] + lin.cim[-1] @ u[-1], p.xf, atol=1e-6)
        assert np.all(res.controls[b, n:] == 0)
        alone = rollout(ckpt, [p], rtg0[b : b + 1])
        np.testing.assert_allclose(
            alone.controls[0, :n], u, rtol=1e-3, atol=1e-4
        )  # float32 rounding, fed back
    raw = rollout(ckpt, problems, rtg0, close_terminal=0)
    np.testing.assert_allclose(raw.terminal_error, res.terminal_error)
    assert res.tensor().shape == (3, max(p.n_steps for p in problems), 9)
    np.testing.assert_array_equal(res.tensor()[..., :6], res.states)
    again = rollout(
        ckpt, problems, rtg0
    )  # c₁ of each trajectory (the LTV model's), the same on a rerun
    from tradespace.optimize.model import Model

    for b, p in enumerate(problems):
        n = p.n_steps
        safety = Model.build(p, "linear").safety
        c1 = safety.evaluate(again.states[b, :n], again.controls[b, :n]).c1
        assert c1 == safety.evaluate(res.states[b, :n], res.controls[b, :n]).c1
    assert np.all(
        res.dv <= res.dv_raw + np.linalg.norm(res.controls - raw.controls, axis=2).sum(1) + 1e-9
    )
    three = rollout(ckpt, problems, rtg0, close_terminal=3)  # only the last 3 impulses corrected
    for b, p in enumerate(problems):
        np.testing.assert_allclose(
            three.controls[b, : p.n_steps - 3], raw.controls[b, : p.n_steps - 3]
        )
    # mixed precision changes the controls only slightly and still closes the terminal exactly
    half = rollout(ckpt, problems, rtg0, precision="bf16")
    np.testing.assert_allclose(half.dv, res.dv, rtol=0.05)
    for b, p in enumerate(problems):
        n = p.n_steps
        np.testing.assert_allclose(
            half.states[b, n - 1] + p.dynamics().cim[-1] @ half.controls[b, n - 1], p.xf, atol=1e-6
        )
    with pytest.raises(ValueError, match="precision"):
        rollout(ckpt, problems, rtg0, precision="fp8")
    with pytest.raises(ValueError, match="closing"):
        rollout(ckpt, problems, rtg0, closing="magic")


def test_a_batch_in_any_order_of_horizons_gives_each_trajectory_its_own_rollout(
    tiny_model, monkeypatch
):
    """The rollout sorts its batch by horizon and drops finished rows (and their cache) as it goes:
    the result must still come back in the caller's order, each row as if rolled out alone."""
    from tradespace.model import compiled

    out, _ = tiny_model
    ckpt = checkpoint.load(out)
    problems = [scenarios.sample("leo", 5, 3, n_steps=n) for n in (12, 30, 20)] + [
        scenarios.sample("leo", 21, 0)
    ]
    rtg0 = np.array([solve_cvx(p).cost for p in problems])
    for backend in ("eager", "onnx"):
        cls = compiled.EagerDecoder if backend == "eager" else compiled.OnnxDecoder
        decoded, step = [], cls.step
        monkeypatch.setattr(
            cls,
            "step",
            lambda self, cache, k, goal, *rest, _s=step: (
                decoded.append(len(goal)),
                _s(self, cache, k, goal, *rest),
            )[1],
        )
        res = rollout(ckpt, problems, rtg0, backend=backend)
        n_all = np.array([p.n_steps for p in problems])  # only the rows still flying are decoded
        assert decoded == [int(np.sum(n_all > k)) for k in range(n_all.max())]
        np.testing.assert_array_equal(res.n_steps, [p.n_steps for p in problems])
        swapped = rollout(ckpt, problems[::-1], rtg0[::-1], backend=backend)
        for b, p in enumerate(problems):
            n = p.n_steps
            alone = rollout(ckpt, [p], rtg0[b : b + 1], backend=backend)
            np.testing.assert_allclose(
                res.controls[b, :n], alone.controls[0, :n], rtol=1e-3, atol=1e-4
            )
            np.testing.assert_allclose(
                swapped.controls[len(problems) - 1 - b], res.controls[b], rtol=1e-3, atol=1e-4
            )
            np.testing.assert_allclose(
                res.states[b, n - 1] + p.dynamics().cim[-1] @ res.controls[b, n - 1],
                p.xf,
                atol=1e-6,
            )
            assert np.all(res.controls[b, n:] == 0) and np.all(res.states[b, n:] == 0)


def test_the_cache_keeps_its_first_rows_without_copying():
    from tradespace.model.cache import KVCache

    cfg = ARTConfig(n_layer=2, n_head=2, n_embd=8)
    cache = KVCache(cfg, 3, 12, initial=6)
    keys = [np.arange(3 * 2 * 4 * 6, dtype=np.float32).reshape(3, 2, 4, 6) for _ in range(2)]
    values = [np.ones((3, 2, 6, 4), np.float32) for _ in range(2)]
    cache.append(keys, values)
    before = cache.kT[0]
    cache.keep(2)
    assert cache.batch == 2 and np.shares_memory(cache.kT[0], before)
    np.testing.assert_array_equal(cache.kT[1][..., :6], keys[1][:2])
    cache.append([k[:2] for k in keys], [v[:2] for v in values])  # grows past its first block
    assert cache.length == 12 and cache.kT[0].shape == (2, 2, 4, 12)
    np.testing.assert_array_equal(cache.kT[0][..., 6:], keys[0][:2])


def test_the_least_dv_closing_keeps_the_burn_pattern_and_adds_less_than_least_norm():
    """Both closings reach the waypoint exactly; least-dv re-balances ART's burns (idle epochs stay
    nearly idle) and delivers less Δv than the least-norm correction, which fires at every epoch,
    and its reweighted steps deliver less than one step."""
    ckpt = checkpoint.load(checkpoint.shipped("elliptic"))
    problems = [scenarios.sample("elliptic", 4242, i) for i in range(8)]
    lins = [p.dynamics() for p in problems]
    rtg0 = np.array([solve_cvx(p, lin).cost for p, lin in zip(problems, lins)])
    raw = rollout(ckpt, problems, rtg0, lins, close_terminal=0)
    closed = {c: rollout(ckpt, problems, rtg0, lins, closing=c) for c in ("least-norm", "least-dv")}
    for res in closed.values():
        np.testing.assert_allclose(res.dv_raw, raw.dv)  # the same rollout before its closing
        for b, (p, lin) in enumerate(zip(problems, lins)):
            n = p.n_steps
            np.testing.assert_allclose(
                res.states[b, n - 1] + lin.cim[-1] @ res.controls[b, n - 1], p.xf, atol=1e-5
            )
    assert np.mean(closed["least-dv"].dv) < np.mean(closed["least-norm"].dv)
    idle = (
        np.linalg.norm(raw.controls, axis=2) < 1e-3 * raw.controls.max()
    )  # epochs ART leaves idle
    added = {c: np.linalg.norm(r.controls, axis=2)[idle].sum() for c, r in closed.items()}
    # measured, one step: 0.095 (the elliptic model shipped until the eighth session), 0.101 (its
    # mean-j2 fine-tune); four steps: 0.31 (the tenth session's model); a closing that fires at
    # every epoch, as least-norm does, gives 1
    assert added["least-dv"] < 0.5 * added["least-norm"]
    one_step = rollout(ckpt, problems, rtg0, lins, closing="least-dv", closing_steps=1)
    assert np.mean(closed["least-dv"].dv) < np.mean(
        one_step.dv
    )  # the elliptic model's default: 4 steps
    for bad in (0, 2.5, True):
        with pytest.raises(InputError, match="closing_steps"):
            rollout(ckpt, problems[:1], rtg0[:1], lins[:1], closing_steps=bad)


def test_train_command_from_the_cli(tiny_data, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "cli-model"
    cmd = [
        sys.executable,
        "-m",
        "tradespace.cli",
        "train",
        "--data",
        str(tiny_data),
        "--preset",
        "cpu",
        "--out",
        str(out),
        "--max-steps",
        "3",
        "--quiet",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (
        "3 steps" in r.stdout
        and (out / "model.safetensors").exists()
        and (out / "loss.png").exists()
    )
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 2 and "--resume" in again.stderr and "Traceback" not in again.stderr
    other = subprocess.run(
        cmd[:-2] + ["5", "--quiet", "--resume", "--zem"], capture_output=True, text=True
    )
    assert other.returncode == 2 and "was started with another model (zem = False)" in other.stderr
    assert "Traceback" not in other.stderr and len(other.stderr.strip().splitlines()) == 1
    more = subprocess.run(cmd[:-2] + ["5", "--quiet", "--resume"], capture_output=True, text=True)
    assert more.returncode == 0 and "5 steps" in more.stdout


def test_the_zero_effort_miss_is_where_a_free_drift_arrives_and_training_computes_the_rollouts():
    from types import SimpleNamespace

    problems = [scenarios.sample("elliptic", 3, i, n_steps=n) for i, n in enumerate((35, 50, 41))]
    lins = [p.dynamics() for p in problems]
    n = np.array([p.n_steps for p in problems])
    stm, _ = stack(lins)  # the rollout's padded matrices
    drift = drift_to_end(stm, n)
    # training rebuilds the maps from a split's stored chiefs and Δt (a split of these three problems)
    split = SimpleNamespace(
        scenario="elliptic",
        mask=np.arange(50)[None, :] < n[:, None],
        dt=np.full(3, problems[0].dt),
        chief=np.stack([p.chief.as_array() for p in problems]),
        n_steps=n,
    )
    np.testing.assert_allclose(drift_maps(split), drift, rtol=1e-12, atol=1e-12)
    g = np.random.default_rng(0)
    states = g.standard_normal((3, 50, 6)) * 1e4
    xf = np.stack([p.xf for p in problems])
    zem = zero_effort_miss(drift, states, xf)
    for b, (p, lin) in enumerate(zip(problems, lins)):
        for k in (0, 17, p.n_steps - 2, p.n_steps - 1):
            x = states[b, k]
            for j in range(k, p.n_steps - 1):  # coast, no burn, to the last epoch
                x = lin.stm[j] @ x
            np.testing.assert_allclose(zem[b, k], x - p.xf, rtol=1e-9, atol=1e-6)
        np.testing.assert_array_equal(
            drift[b, p.n_steps - 1 :], np.broadcast_to(np.eye(6), (50 - p.n_steps + 1, 6, 6))
        )


def test_a_zem_model_is_fed_in_the_rollout_the_observation_it_was_trained_on(
    tiny_data, tmp_path, monkeypatch
):
    from tradespace.model import compiled

    out = tmp_path / "zem"
    tcfg = replace(
        TRAIN_PRESETS["cpu"], batch_size=8, warmup_steps=0, eval_every=10, checkpoint_every=10
    )
    train(
        tiny_data,
        out,
        max_steps=10,
        progress=False,
        model_config=replace(TINY, zem=True),
        train_config=tcfg,
    )
    ckpt = checkpoint.load(out)
    assert ckpt.config.zem and ckpt.config.obs_dim == 6 and ckpt.config.tokens_per_step == 6
    assert json.loads((out / "config.json").read_text())["model"]["zem"] is True
    fed = []
    real = compiled.decoder

    def spy(*args, **kwargs):
        dec = real(*args, **kwargs)
        step = dec.step
        dec.step = lambda cache, k, goal, state, rtg, ctg, obs, prev: (
            fed.append(obs.copy()),
            step(cache, k, goal, state, rtg, ctg, obs, prev),
        )[1]
        return dec

    monkeypatch.setattr(compiled, "decoder", spy)
    problems = [scenarios.sample("leo", 21, 0), scenarios.sample("leo", 5, 3, n_steps=30)]
    res = rollout(ckpt, problems, np.array([solve_cvx(p).cost for p in problems]), close_terminal=0)
    n = res.n_steps
    mask = np.arange(n.max())[None, :] < n[:, None]
    stm, _ = stack([p.dynamics() for p in problems])
    tok = tokenize(
        res.states,
        res.controls,
        np.zeros(mask.shape, bool),
        mask,
        np.stack([p.xf for p in problems]),
        ckpt.norm,
        drift=drift_to_end(stm, n),
    )
    np.testing.assert_allclose(np.stack(fed, axis=1)[mask], tok.obs[mask], rtol=1e-5, atol=1e-6)


def test_learning_rate_schedule_warms_up_holds_and_decays():
    from tradespace.model.train import TrainConfig, learning_rate

    cfg = TrainConfig(
        lr=1e-3, batch_size=8, grad_accum=1, warmup_steps=10, max_steps=100, decay_from=60
    )
    lr = np.array([learning_rate(cfg, s) for s in range(100)])
    assert lr[0] == pytest.approx(1e-4) and lr[9] == pytest.approx(1e-3)
    assert np.all(lr[10:61] == pytest.approx(1e-3))
    assert np.all(np.diff(lr[60:]) < 0) and learning_rate(cfg, 100) == pytest.approx(1e-4)
    assert learning_rate(replace(cfg, decay_from=None), 99) == pytest.approx(1e-3)


def test_fine_tuning_starts_from_the_checkpoint_and_keeps_its_normalization(
    tiny_model, tiny_data, tmp_path
):
    """--init: step 0 of the fine-tuned run is the checkpoint's network (its validation loss, not a
    random one's), the normalization is the checkpoint's, the config records where it came from,
    and a mismatched request is refused in one line."""
    src, _ = tiny_model
    start = checkpoint.load(src)
    cfg = replace(
        TRAIN_PRESETS["cpu"], batch_size=8, warmup_steps=0, eval_every=1, checkpoint_every=5
    )
    out = tmp_path / "ft"
    res = train(tiny_data, out, max_steps=5, progress=False, train_config=cfg, init=src, lr=1e-4)
    tuned = checkpoint.load(out)
    assert tuned.norm.to_dict() == start.norm.to_dict() and tuned.config == start.config
    assert tuned.meta["init"]["weights_sha256"] == start.weights_sha256
    assert tuned.meta["train"]["lr"] == 1e-4
    # the seeds of every dataset behind the weights travel with each fine-tune (evaluation refuses them)
    assert tuned.training_seeds == tuple(
        sorted({*start.training_seeds, tuned.meta["data"]["seed"]})
    )
    older = tmp_path / "older"
    shutil.copytree(src, older)
    meta = json.loads((older / "config.json").read_text())
    (older / "config.json").write_text(json.dumps({**meta, "training_seeds": [99]}))
    train(tiny_data, tmp_path / "ft2", max_steps=1, progress=False, train_config=cfg, init=older)
    assert 99 in checkpoint.load(tmp_path / "ft2").training_seeds
    fresh = train(
        tiny_data,
        tmp_path / "fresh",
        max_steps=1,
        progress=False,
        model_config=TINY,
        train_config=replace(cfg, lr=1e-12),
    )
    first = json.loads((out / "history.json").read_text())[0]["val"]
    assert (
        first < 0.5 * fresh.val_loss
    )  # one tiny step from the trained weights, not from random ones
    assert res.steps == 5
    with pytest.raises(ValueError, match="do not give another model"):
        train(
            tiny_data,
            tmp_path / "x",
            max_steps=2,
            progress=False,
            train_config=cfg,
            init=src,
            zem=True,
        )
    with pytest.raises(ValueError, match="learning rate"):
        train(
            tiny_data,
            tmp_path / "y",
            max_steps=2,
            progress=False,
            train_config=cfg,
            init=src,
            lr=-1.0,
        )
