"""Training: overfitting a tiny dataset, closed-loop selection, resume, the CLI, the schedule, fine-tuning."""

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from model_helpers import TINY  # noqa: E402

from tradespace.model import checkpoint  # noqa: E402
from tradespace.model.batches import prepare  # noqa: E402
from tradespace.model.train import TRAIN_PRESETS, evaluate, train  # noqa: E402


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


def test_train_command_from_the_cli(tiny_data, tmp_path, capsys):
    """`tradespace train` as its own process trains and writes the checkpoint; run again (in this
    process, through the same main) it refuses to overwrite without --resume, refuses a resume with
    another model in one line, and resumes to more steps."""
    import subprocess
    import sys

    from tradespace.cli import main

    out = tmp_path / "cli-model"
    args = ["train", "--data", str(tiny_data), "--preset", "cpu", "--out", str(out)]
    r = subprocess.run(
        [sys.executable, "-m", "tradespace.cli", *args, "--max-steps", "3", "--quiet"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert (
        "3 steps" in r.stdout
        and (out / "model.safetensors").exists()
        and (out / "loss.png").exists()
    )
    capsys.readouterr()
    assert main([*args, "--max-steps", "3", "--quiet"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--max-steps", "5", "--quiet", "--resume", "--zem"]) == 2
    err = capsys.readouterr().err
    assert (
        "was started with another model (zem = False)" in err and len(err.strip().splitlines()) == 1
    )
    assert main([*args, "--max-steps", "5", "--quiet", "--resume"]) == 0
    assert "5 steps" in capsys.readouterr().out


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
