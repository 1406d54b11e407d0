"""Data aggregation: relabelling keeps the source's instances and CVX copies, replaces a label only
by a cheaper converged refinement that is safe on the label model, resumes after a kill to the same
data, and refuses an output that is the source, a generated dataset, or built from a changed source."""

import json
import shutil

import numpy as np
import pytest

from tradespace import dataset
from tradespace.dataset.reader import load
from tradespace.dataset.store import (
    DatasetError,
    read_manifest,
    read_shard,
    write_manifest,
    write_shard,
)
from tradespace.model.aggregate import aggregate
from tradespace.model.checkpoint import load as load_checkpoint
from tradespace.model.checkpoint import shipped
from tradespace.optimize.model import Model
from tradespace.scenarios import Problem

ARGS = dict(scenario="elliptic", count=6, seed=5, shard_size=3, progress=False, fidelity="mean-j2")
MODEL = shipped("elliptic")


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    out = tmp_path_factory.mktemp("source")
    dataset.generate(out=out, workers=1, **ARGS)
    return out


@pytest.fixture(scope="module")
def relabelled(source, tmp_path_factory):
    out = tmp_path_factory.mktemp("relabelled") / "agg"
    aggregate(source, MODEL, out, workers=1, progress=False)
    return out


def _same(a, b):
    for method in ("cvx", "scp"):
        x, y = load(a, method), load(b, method)
        for key in ("index", "states", "controls", "violated", "cost", "label_from"):
            np.testing.assert_array_equal(
                getattr(x, key), getattr(y, key), err_msg=f"{method}.{key}"
            )


def test_labels_are_replaced_only_by_cheaper_safe_refinements(source, relabelled):
    before, after = load(source, "scp"), load(relabelled, "scp")
    np.testing.assert_array_equal(before.index, after.index)
    cvx_before, cvx_after = load(source, "cvx"), load(relabelled, "cvx")
    np.testing.assert_array_equal(cvx_before.states, cvx_after.states)
    np.testing.assert_array_equal(cvx_before.violated, cvx_after.violated)
    assert set(before.label_from) == {"cvx"}
    art = after.label_from == "art"
    assert (
        art.any() and (~art).any()
    )  # this fixed data has both kinds (seed 5: ART-SCP cheaper on 1 of 6)
    keep = ~art
    np.testing.assert_array_equal(after.controls[keep], before.controls[keep])
    np.testing.assert_array_equal(after.cost[keep], before.cost[keep])
    assert np.all(after.cost[art] < before.cost[art])
    for j in np.flatnonzero(art):  # an independent check of each new label on the label model
        p = Problem.from_json(after.problem[j])
        n = after.n_steps[j]
        x, u = after.states[j, :n], after.controls[j, :n]
        assert after.cost[j] == pytest.approx(np.linalg.norm(u, axis=1).sum(), rel=1e-9)
        safety = Model.build(p, "mean-j2").safety
        assert not safety.evaluate(x, u).violated.any() and after.c1[j] == 0
        np.testing.assert_array_equal(after.violated[j, :n], np.zeros(n, bool))
    info = dataset.info(relabelled)
    assert info["aggregated"]["weights_sha256"] == load_checkpoint(MODEL).weights_sha256
    assert info["label_from"] == {"art": int(art.sum()), "cvx": int(keep.sum())}
    assert info["failed"] == dataset.info(source)["failed"]
    json.dumps(info)


def test_a_killed_aggregation_resumes_to_the_same_data(source, relabelled, tmp_path):
    out = tmp_path / "agg"

    def stop(entry):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        aggregate(source, MODEL, out, workers=1, progress=False, on_shard=stop)
    assert len(read_manifest(out)["shards"]) == 1
    report = aggregate(source, MODEL, out, workers=1, progress=False)
    assert report.done_shards == report.total_shards == 2
    _same(out, relabelled)


def test_refuses_the_source_a_generated_dataset_and_a_changed_source(source, relabelled, tmp_path):
    with pytest.raises(DatasetError, match="new directory"):
        aggregate(source, MODEL, source, workers=1, progress=False)
    other = tmp_path / "generated"
    shutil.copytree(source, other)
    with pytest.raises(DatasetError, match="generated dataset"):
        aggregate(source, MODEL, other, workers=1, progress=False)
    # the source of a half-done aggregation is regenerated with different data: never mixed
    changed, out = tmp_path / "changed", tmp_path / "agg"
    shutil.copytree(source, changed)
    with pytest.raises(KeyboardInterrupt):
        aggregate(
            changed,
            MODEL,
            out,
            workers=1,
            progress=False,
            on_shard=lambda e: (_ for _ in ()).throw(KeyboardInterrupt()),
        )
    (done,) = read_manifest(out)["shards"]
    data = read_shard(changed / done)
    data.kept[0].scp.cost += 1.0
    manifest = read_manifest(changed)
    manifest["shards"][done] = write_shard(changed, data)
    write_manifest(changed, manifest)
    with pytest.raises(DatasetError, match=f"{done}.*changed"):
        aggregate(changed, MODEL, out, workers=1, progress=False)


def test_cli_names_a_bad_model_or_source_in_one_line(source, tmp_path, capsys):
    from tradespace.cli import main

    for data, model in (
        (source, tmp_path / "no-model"),
        (tmp_path, MODEL),
        (source, shipped("leo")),
    ):
        assert (
            main(
                [
                    "dataset",
                    "aggregate",
                    "--data",
                    str(data),
                    "--model",
                    str(model),
                    "--out",
                    str(tmp_path / "out"),
                    "--quiet",
                ]
            )
            == 2
        )
        err = capsys.readouterr().err
        assert err.startswith("tradespace: error: ") and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()
