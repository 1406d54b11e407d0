"""Data aggregation: a dataset relabelled with refinements reached from a model's own rollouts.

It sits in the model layer (it rolls a checkpoint out) and writes an ordinary dataset through the
dataset layer's own shard loop and format.

Training on SCP solutions reached from ART's own warm starts: for every kept instance of a
dataset, roll the model out (RTG₀ = the stored CVX cost, as everywhere), repair the closed
rollout's passive safety as the product does (:mod:`tradespace.optimize.repair`), refine it with
SCvx* on the dataset's own label model (:func:`tradespace.dataset.generate.label_model`), and keep
as the instance's SCP label the cheaper converged of the stored CVX-SCP label and this
ART-SCP solution. Everything else (the CVX copy, the split, the failures) is the source's.

Why one label per instance and not both: CVX-SCP and ART-SCP often converge to different local
optima, and a model trained by mean squared error on both would learn their average, which is
neither. The cheaper of the two is the paper's SCP-min, J*, the very cost the evaluation and the
closed-loop selection measure the model's Δv against. Each label records which warm start it came
from (``label_from``: "cvx" or "art").

The output is an ordinary dataset directory (same scenario, seed, fidelity, chief draw, shard
ranges), with ``aggregated`` in its manifest naming the source directory and the model (weights'
SHA-256), and each shard entry its source shard's checksum. It is resumable like generation:
rerunning the same command relabels exactly the shards still missing (a grown source adds its new
shards); a source shard that changed since it was relabelled is an error, never a silent mix.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tradespace.atomic import output_directory
from tradespace.dataset.generate import (
    GenerateReport,
    label_model,
    method_record,
    plan,
    report,
    solve_into,
)
from tradespace.dataset.reader import verified_shards
from tradespace.dataset.store import (
    DatasetError,
    ShardData,
    manifest_chiefs,
    manifest_fidelity,
    read_manifest,
    read_shard,
    shard_name,
    write_manifest,
)
from tradespace.model.checkpoint import load


@dataclass(frozen=True)
class AggregateTask:
    """Relabel one source shard file with ``model_dir``'s rollouts, on ``fidelity``'s label model."""

    source: str
    model_dir: str
    fidelity: str


def aggregate_shard(task: AggregateTask) -> ShardData:
    """A worker's task: one ART rollout batch for the shard's instances, then ART-SCP on each."""
    import torch

    from tradespace.model.rollout import rollout
    from tradespace.optimize import solve_scp
    from tradespace.optimize.repair import repaired_solution
    from tradespace.scenarios import Problem

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    data = read_shard(Path(task.source))
    if data.kept:
        ckpt = load(task.model_dir)
        problems = [Problem.from_json(r.problem_json) for r in data.kept]
        lins = [p.dynamics() for p in problems]
        roll = rollout(ckpt, problems, np.array([r.cvx.cost for r in data.kept]), lins)
        for b, (rec, p, lin) in enumerate(zip(data.kept, problems, lins)):
            model = label_model(p, task.fidelity, lin)
            start = repaired_solution(model, roll.solution(b))  # the product's warm start
            sol = solve_scp(model, initial=start)
            if sol.converged and sol.cost < rec.scp.cost:
                rec.scp = method_record(
                    sol, model.safety.evaluate(sol.states, sol.controls).violated
                )
                rec.label_from = "art"
    data.runtime_s = time.perf_counter() - t0
    return data


def aggregate(
    data: Path | str,
    model: Path | str,
    out: Path | str,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    on_shard: Callable[[dict], None] | None = None,
) -> GenerateReport:
    """Relabel (or resume relabelling) dataset ``data`` with checkpoint ``model``'s ART-SCP into
    ``out`` (module docstring). Raises DatasetError for an unusable source or output directory,
    CheckpointError for an unusable model or one trained for another scenario."""
    data, t0 = Path(data), time.perf_counter()
    source, _ = verified_shards(data)
    scenario = source["scenario"]
    ckpt = load(model, scenario=scenario)
    origin = {"data": str(data), "model": str(model), "weights_sha256": ckpt.weights_sha256}
    if Path(out).resolve() == data.resolve():
        raise DatasetError(f"{out}: the output must be a new directory, not the source dataset")
    with output_directory(out) as out:
        existing = read_manifest(out)
        if (
            existing is not None
            and existing.get("aggregated", {}).get("weights_sha256") != ckpt.weights_sha256
        ):
            raise DatasetError(
                f"{out}: holds {'another aggregation' if 'aggregated' in existing else 'a generated dataset'}"
                f" (not this model's relabelling of {data}); use another --out"
            )
        manifest, specs, notes = plan(
            out,
            scenario,
            int(source["count"]),
            int(source["seed"]),
            int(source["shard_size"]),
            manifest_fidelity(source),
            manifest_chiefs(source),
        )
        manifest["aggregated"] = origin
        write_manifest(out, manifest)
        for name, entry in manifest["shards"].items():
            src = source["shards"].get(name)
            if src is None or entry.get("source_sha256", src["sha256"]) != src["sha256"]:
                raise DatasetError(
                    f"{out / name}: its source shard {data / name} changed or vanished since it was "
                    "relabelled; use another --out"
                )
        todo = [s for s in specs if shard_name(s.shard_id) in source["shards"]]
        tasks = [
            AggregateTask(str(data / shard_name(s.shard_id)), str(model), manifest_fidelity(source))
            for s in todo
        ]
        total = sum(e["stop"] - e["start"] for e in source["shards"].values())

        def annotate(entry: dict) -> None:  # the source shard each relabelled one came from
            entry["source_sha256"] = source["shards"][entry["file"]]["sha256"]

        solve_into(
            out,
            manifest,
            aggregate_shard,
            tasks,
            total,
            workers,
            scheduler,
            f"{scenario} aggregation",
            progress,
            on_shard,
            annotate,
        )
        return report(out, manifest, len(source["shards"]), notes, t0)
