"""Dataset generation: CVX + CVX-initialized SCvx* per sampled instance, sharded, parallel, resumable.

The SCvx* labels are solved on one of two models (``fidelity``, recorded in the manifest; a
dataset never mixes them): ``linear``, the paper's LTV model with passive safety checked at the
N_s = 30 drift samples (what the shipped models were trained on), or ``mean-j2``, the model
refinement uses everywhere else: exact secular-J2 motion, safety on the dense drift epochs
(``DRIFT_OVERSAMPLE``). Why both: a ``linear`` label violates the dense mean-j2 check at a
median of several maneuvers, so a model trained on it cannot learn what refinement calls safe
(docs/datasets.md measures it).

Elliptic chiefs are drawn from the paper's grid (``chiefs="grid"``, default) or over its ranges
without the grid (``"continuous"``, :func:`tradespace.scenarios.continuous_chief`); recorded in
the manifest like the fidelity, and never mixed in one dataset.

Work is split into shards of consecutive instance indices. A worker solves one shard and returns
its data; only the coordinating process writes files (atomically, then the manifest), so a killed
run leaves finished shards and an accurate manifest, and rerunning the same command solves exactly
the missing shards: no instance is lost or duplicated. Workers are local processes by default
(all cores) or the workers of a Dask distributed cluster (``scheduler="tcp://HOST:PORT"``); both
run the same :func:`solve_shard`, and the result depends only on (scenario, seed, index) and the
manifest's fidelity and chief draw.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tradespace import scenarios
from tradespace.atomic import file_sha256, output_directory
from tradespace.dataset.store import (
    MANIFEST_FORMAT,
    VERSION,
    DatasetError,
    InstanceRecord,
    MethodRecord,
    ShardData,
    check_shard,
    manifest_chiefs,
    manifest_fidelity,
    read_manifest,
    shard_name,
    write_manifest,
    write_shard,
)
from tradespace.errors import InputError
from tradespace.fidelity import FIDELITIES, PAPER_FIDELITY
from tradespace.parallel import ParallelError, run_tasks

DEFAULT_SHARD_SIZE = 100
MAX_SHARDS = (
    100_000  # shards of one dataset: its plan and manifest stay small (cli.args.MAX_SHARDS)
)


@dataclass(frozen=True)
class ShardSpec:
    scenario: str
    seed: int
    shard_id: int
    start: int
    stop: int
    fidelity: str = PAPER_FIDELITY
    chiefs: str = "grid"


def method_record(sol, violated: np.ndarray) -> MethodRecord:
    return MethodRecord(
        states=np.asarray(sol.states),
        controls=np.asarray(sol.controls),
        violated=violated,
        cost=float(sol.cost),
        c1=int(violated.sum()),
        iterations=int(sol.iterations),
        converged=bool(sol.converged),
        status=str(sol.status),
        runtime_s=float(sol.runtime_s),
    )


def _violated(safety, sol) -> np.ndarray:
    """Per step ``(N,)``: whether ``sol``'s chance constraint is violated on ``safety``. A trajectory
    that leaves the exact model's domain (servicer e < 0 or ≥ 1: a CVX solution on a mean-j2
    dataset can) has no defined drift there, so every constrained step counts as violated."""
    try:
        return safety.evaluate(sol.states, sol.controls).violated
    except ValueError:
        violated = np.zeros(len(sol.controls), dtype=bool)
        violated[safety.steps] = True
        return violated


def label_model(p, fidelity: str, lin=None):
    """The :class:`tradespace.optimize.model.Model` a dataset's labels are solved and counted on:
    ``linear``, the paper's model at its N_s drift samples (what the shipped ART saw), or
    ``mean-j2``, refinement's (exact secular J2, dense drift epochs; a label's states are then its
    exact propagation). ``lin``: the problem's dynamics if already discretized."""
    from tradespace.optimize.model import Model

    return (
        Model.build(p, fidelity, lin, oversample=1)
        if fidelity == PAPER_FIDELITY
        else Model.build(p, fidelity, lin)
    )


def solve_instance(
    scenario: str, seed: int, index: int, fidelity: str = PAPER_FIDELITY, chiefs: str = "grid"
) -> tuple[InstanceRecord | None, str]:
    """Solve instance ``index``: (record, "converged") if SCP converged, else (None, why not).
    The violated flags of both records (the CTG labels) are counted on the same safety model."""
    from tradespace.optimize import solve_cvx, solve_scp

    p = scenarios.sample(scenario, seed=seed, index=index, chiefs=chiefs)
    model = label_model(p, fidelity)
    lin, safety = model.lin, model.safety
    cvx = solve_cvx(p, lin)
    if not cvx.ok:
        return None, f"cvx_{cvx.status}"
    scp = solve_scp(model, initial=cvx)
    if not scp.converged:
        return None, scp.status
    cvx.converged = True
    rec = InstanceRecord(
        index=index,
        problem_json=p.to_json(),
        chief=p.chief.as_array(),
        dt=p.dt,
        x0=p.x0,
        xf=p.xf,
        cvx=method_record(cvx, _violated(safety, cvx)),
        scp=method_record(scp, safety.evaluate(scp.states, scp.controls).violated),
    )
    return rec, "converged"


def solve_shard(spec: ShardSpec) -> ShardData:
    """Solve every instance of a shard (runs in a worker process or on a Dask worker)."""
    t0 = time.perf_counter()
    data = ShardData(spec.scenario, spec.seed, spec.shard_id, spec.start, spec.stop)
    for index in range(spec.start, spec.stop):
        rec, status = solve_instance(spec.scenario, spec.seed, index, spec.fidelity, spec.chiefs)
        if rec is None:
            data.failed.append((index, status))
        else:
            data.kept.append(rec)
    data.runtime_s = time.perf_counter() - t0
    return data


# ----- planning and resuming -------------------------------------------------------------------


def plan(
    out: Path,
    scenario: str,
    count: int,
    seed: int,
    shard_size: int,
    fidelity: str = PAPER_FIDELITY,
    chiefs: str = "grid",
) -> tuple[dict, list[ShardSpec], list[str]]:
    """Load or create the manifest; return it, the shards still to do, and messages about repairs.

    A shard file not in the manifest (the run was killed between writing it and recording it) is
    adopted if it checks out. A recorded shard that is missing, or whose checksum no longer matches,
    is solved again; a corrupt file is first renamed to ``<name>.corrupt`` (kept for inspection,
    never reused or silently overwritten). Anything else that does not fit is an error naming the
    file. The caller holds ``out`` (:func:`tradespace.atomic.output_directory`).
    """
    notes: list[str] = []
    manifest = read_manifest(out)
    if manifest is None:
        if any(out.glob("shard-*.h5")):
            raise DatasetError(
                f"{out}: has shard files but no manifest.json; refusing to mix datasets"
            )
        manifest = {
            "format": MANIFEST_FORMAT,
            "version": VERSION,
            "scenario": scenario,
            "seed": seed,
            "count": count,
            "shard_size": shard_size,
            "fidelity": fidelity,
            "chiefs": chiefs,
            "shards": {},
        }
    else:
        want = (scenario, seed, shard_size, fidelity, chiefs)
        have = (
            manifest["scenario"],
            manifest["seed"],
            manifest["shard_size"],
            manifest_fidelity(manifest),
            manifest_chiefs(manifest),
        )
        if want != have:
            raise DatasetError(
                f"{out}: holds a dataset with (scenario, seed, shard size, fidelity, chiefs) = {have}, "
                f"not {want}; use another --out"
            )
        manifest["count"] = max(int(manifest["count"]), count)
    specs = []
    for shard_id, start in enumerate(range(0, count, shard_size)):
        stop = min(start + shard_size, count)
        name = shard_name(shard_id)
        path = out / name
        entry = manifest["shards"].get(name)
        if entry is not None:
            if (entry["start"], entry["stop"]) != (start, stop):
                raise DatasetError(
                    f"{name}: covers [{entry['start']}, {entry['stop']}) but this run needs "
                    f"[{start}, {stop}); a count that is not a multiple of the shard size can "
                    "only be extended with a new --out"
                )
            if path.exists() and file_sha256(path) == entry["sha256"]:
                continue
            del manifest["shards"][name]
            if path.exists():
                kept = path.with_name(name + ".corrupt")
                os.replace(path, kept)
                notes.append(
                    f"{name}: checksum did not match the manifest (corrupt); moved to {kept.name}, solving "
                    "it again"
                )
            else:
                notes.append(f"{name}: listed in the manifest but missing; solving it again")
        elif path.exists():
            check_shard(path, scenario, seed, start, stop)
            notes.append(f"{name}: found complete but unrecorded (previous run stopped); adopted")
            manifest["shards"][name] = _entry_from_file(path, start, stop)
            continue
        specs.append(ShardSpec(scenario, seed, shard_id, start, stop, fidelity, chiefs))
    write_manifest(out, manifest)
    return manifest, specs, notes


def _entry_from_file(path: Path, start: int, stop: int) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        kept = int(f["index"].shape[0])
        failed: dict[str, int] = {}
        for s in f["failed/status"].asstr()[:]:
            failed[s] = failed.get(s, 0) + 1
    return {
        "file": path.name,
        "start": start,
        "stop": stop,
        "kept": kept,
        "failed": failed,
        "sha256": file_sha256(path),
        "runtime_s": None,
    }


@dataclass
class GenerateReport:
    out: Path
    done_shards: int
    total_shards: int
    kept: int
    failed: dict[str, int]
    notes: list[str]
    elapsed_s: float


def generate(
    scenario: str,
    count: int,
    out: Path | str,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    shard_size: int = DEFAULT_SHARD_SIZE,
    progress: bool = True,
    on_shard: Callable[[dict], None] | None = None,
    fidelity: str = PAPER_FIDELITY,
    chiefs: str = "grid",
) -> GenerateReport:
    """Generate (or resume) ``count`` instances of ``scenario`` into ``out``, labels solved on
    ``fidelity``, elliptic chiefs drawn by ``chiefs`` (module docstring).

    ``workers``: local processes (default: all cores); ``scheduler``: a Dask scheduler address
    instead. Returns a report; raises DatasetError for an unusable directory, OutputError for one
    that cannot be written or that another run holds (one writer per directory), and lets
    KeyboardInterrupt through after the finished shards are safely recorded.
    """
    if scenario not in scenarios.SCENARIOS:
        raise DatasetError(
            f"unknown scenario {scenario!r}; expected one of {', '.join(scenarios.SCENARIOS)}"
        )
    if count < 1 or shard_size < 1:
        raise DatasetError("count and shard size must be >= 1")
    if -(-count // shard_size) > MAX_SHARDS:
        raise DatasetError(
            f"--count {count:,} in shards of {shard_size:,} makes {-(-count // shard_size):,} "
            f"shards, more than {MAX_SHARDS:,}; use a --shard-size of at least "
            f"{-(-count // MAX_SHARDS):,}"
        )
    if fidelity not in FIDELITIES:
        raise DatasetError(
            f"unknown fidelity {fidelity!r}; expected one of {', '.join(FIDELITIES)}"
        )
    try:
        scenarios.check_chiefs(scenario, chiefs)
    except InputError as exc:
        raise DatasetError(str(exc)) from None
    with output_directory(out) as out:
        return _generate(
            scenario,
            count,
            out,
            seed,
            workers,
            scheduler,
            shard_size,
            progress,
            on_shard,
            fidelity,
            chiefs,
        )


def _generate(
    scenario: str,
    count: int,
    out: Path,
    seed: int,
    workers: int | None,
    scheduler: str | None,
    shard_size: int,
    progress: bool,
    on_shard: Callable[[dict], None] | None,
    fidelity: str,
    chiefs: str,
) -> GenerateReport:
    t0 = time.perf_counter()
    manifest, specs, notes = plan(out, scenario, count, seed, shard_size, fidelity, chiefs)
    total = -(-count // shard_size)
    solve_into(
        out,
        manifest,
        solve_shard,
        specs,
        count,
        workers,
        scheduler,
        f"{scenario} dataset",
        progress,
        on_shard,
    )
    return report(out, manifest, total, notes, t0)


def solve_into(
    out: Path,
    manifest: dict,
    fn: Callable,
    tasks: list,
    count: int,
    workers: int | None,
    scheduler: str | None,
    desc: str,
    progress: bool,
    on_shard: Callable[[dict], None] | None = None,
    annotate: Callable[[dict], None] | None = None,
) -> None:
    """Run ``fn`` (task → :class:`ShardData`) on ``tasks`` in parallel; write each shard as it comes
    back, then record it in the manifest (so a kill loses at most the shards in flight).
    ``count``: the instances the finished dataset covers (for the progress bar); ``annotate`` adds
    to a shard's manifest entry before it is recorded, ``on_shard`` sees it after."""
    done_instances = sum(
        e["stop"] - e["start"] for e in manifest["shards"].values() if e["stop"] <= count
    )
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=count, initial=done_instances, unit="inst", desc=desc, smoothing=0.05)
    try:
        for data in run_tasks(fn, tasks, workers=workers, scheduler=scheduler):
            entry = write_shard(out, data)
            if annotate is not None:
                annotate(entry)
            manifest["shards"][entry["file"]] = entry
            write_manifest(out, manifest)
            if bar is not None:
                bar.update(data.stop - data.start)
            if on_shard is not None:
                on_shard(entry)
    except ParallelError as exc:
        raise DatasetError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()


def report(
    out: Path, manifest: dict, total_shards: int, notes: list[str], t0: float
) -> GenerateReport:
    """What a directory holds now, as a :class:`GenerateReport` (``t0``: the run's start, perf_counter)."""
    kept = sum(e["kept"] for e in manifest["shards"].values())
    failed: dict[str, int] = {}
    for e in manifest["shards"].values():
        for k, v in e["failed"].items():
            failed[k] = failed.get(k, 0) + v
    return GenerateReport(
        out, len(manifest["shards"]), total_shards, kept, failed, notes, time.perf_counter() - t0
    )
