"""Shared fixtures: the paper's chiefs, and one saved trade study."""

import contextlib
import io

import numpy as np
import pytest
from evaluation_args import SMALL

from tradespace.orbits import OrbitalElements

LEO_CHIEF = OrbitalElements(
    6738.14e3,
    5.58e-4,
    np.radians(51.641),
    np.radians(301.037),
    np.radians(26.18),
    np.radians(68.23),
)
"""The paper's LEO scenario chief (Table: domain randomization)."""

REPRESENTATIVE_CHIEF = OrbitalElements(9.50e6, 0.195, 0.629, 0.0, 4.40, 2.51)
"""The paper's representative elliptic scenario chief (Eq. rep_scenario)."""


@pytest.fixture
def leo_chief() -> OrbitalElements:
    return LEO_CHIEF


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


STUDY_EPOCH = "2026-12-16T00:00:00.000Z"


@pytest.fixture(scope="session")
def saved_study(tmp_path_factory):
    """`tradespace pareto --count 2 --export --epoch STUDY_EPOCH` once for the session (tests of the
    study, of verify and of export share it): (its output directory, what it printed)."""
    from tradespace.cli import main

    out = tmp_path_factory.mktemp("study") / "rep"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert (
            main(["pareto", "--count", "2", "--out", str(out), "--export", "--epoch", STUDY_EPOCH])
            == 0
        )
    return out, buf.getvalue()


@pytest.fixture(scope="session")
def leo_run(tmp_path_factory):
    """One small LEO evaluation (6 scenarios; its Monte Carlo check at 2,000 samples: tests/test_scp.py
    holds the chance constraint to 20,000) shared by the evaluation and browser tests."""
    from tradespace.cli import main

    out = tmp_path_factory.mktemp("eval") / "leo"
    rc = main(
        [
            "evaluate",
            "--experiment",
            "leo",
            "--count",
            "6",
            "--out",
            str(out),
            *SMALL,
        ]
    )
    assert rc == 0
    return out


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """A six-instance LEO dataset (seed 21) shared by the model's tests."""
    from tradespace import dataset

    out = tmp_path_factory.mktemp("tiny-data")
    dataset.generate("leo", 6, out, seed=21, shard_size=3, workers=1, progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_model(tiny_data, tmp_path_factory):
    """model_helpers.TINY trained 400 steps on ``tiny_data``: (its directory, the TrainResult)."""
    from dataclasses import replace

    from model_helpers import TINY

    from tradespace.model.train import TRAIN_PRESETS, train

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
