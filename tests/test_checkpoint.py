"""Checkpoints: the round trip, and every damaged or malformed one refused in one line."""

import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from model_helpers import random_inputs  # noqa: E402

from tradespace import dataset  # noqa: E402
from tradespace.model import checkpoint  # noqa: E402


def test_checkpoint_round_trip_gives_identical_outputs(tiny_model):
    out, _ = tiny_model
    a, b = checkpoint.load(out), checkpoint.load(out)
    inp = random_inputs(2, 10)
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
