"""The resumable evaluation runner: ``tradespace evaluate`` behind :func:`run`.

Runner (:func:`run`): chunks of consecutive indices are independent tasks
(:func:`tradespace.parallel.run_tasks`); each finished chunk is written atomically to
``OUT/chunks/<start>-<stop>.json``; ``OUT/manifest.json`` pins experiment, seed, model weights and
(debris) catalog, and must match on resume. ``--count`` may grow on resume: only indices not yet in
a chunk file are solved. The optional checks (Monte Carlo of the chance constraint, nonlinear
two-body + J2 flight) run afterwards on the first K converged ART-SCP scenarios by index, each
written to ``OUT/checks/<index>.json``. Last come the summary (:mod:`tradespace.evaluation.summary`),
the figures (:mod:`tradespace.evaluation.figures`) and ``OUT/results.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tradespace import jsonio, scenarios
from tradespace.atomic import atomic_write_text, output_directory
from tradespace.errors import TradespaceError
from tradespace.evaluation.markdown import results_markdown
from tradespace.evaluation.sources import (
    DEFAULT_SEED,
    EXPERIMENTS,
    SCENARIO_OF,
    ScenarioSource,
    debris_source,
)
from tradespace.evaluation.summary import C1_BINS, summarize
from tradespace.evaluation.tasks import MC_SAMPLES, CheckTask, ChunkTask, run_check, run_chunk
from tradespace.fidelity import DEFAULT_FIDELITY

CHUNK_SIZE = 20  # scenarios per task and per chunk file
_BEFORE_PINNED = {
    "fidelity": "linear"
}  # what a manifest written before an entry was pinned meant by it
FORMAT = "tradespace-evaluation"
VERSION = 1


class EvaluationError(TradespaceError):
    """A user-facing problem with an evaluation directory or its inputs (one line)."""


@dataclass(frozen=True)
class EvaluationConfig:
    """One ``tradespace evaluate`` run: K checks (Monte Carlo, nonlinear) on converged ART-SCP cases."""

    experiment: str
    count: int
    out: Path
    model_dir: Path
    seed: int = DEFAULT_SEED
    catalog: Path | None = None
    workers: int | None = None
    scheduler: str | None = None
    monte_carlo: int = 20
    nonlinear: int = 20
    mc_samples: int = MC_SAMPLES  # Monte Carlo samples per constrained maneuver
    chunk_size: int = CHUNK_SIZE
    progress: bool = True
    fidelity: str = DEFAULT_FIDELITY


@dataclass
class EvaluationResult:
    """What :func:`run` produced: the summary, the output directory and the files it wrote."""

    summary: dict[str, Any]
    out: Path
    files: list[Path] = field(default_factory=list)
    solved: int = 0  # scenarios solved by this run (the rest came from chunk files)
    notes: list[str] = field(default_factory=list)


@dataclass
class _Work:
    """Worker time spent on the chunks, s (one core each), and the scenarios it covered."""

    seconds: float = 0.0
    scenarios: int = 0

    def add(self, seconds: float, scenarios: int) -> None:
        self.seconds += seconds
        self.scenarios += scenarios


def _write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as one line of strict JSON (non-finite numbers as null), atomically."""
    atomic_write_text(path, jsonio.dumps(obj) + "\n")


def _read_json(path: Path) -> Any | None:
    """The JSON in ``path``; None if it is missing or unreadable."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def _missing_ranges(done: set[int], count: int, chunk: int) -> list[tuple[int, int]]:
    """[start, stop) runs of indices < count not in ``done``, split at multiples of ``chunk``."""
    out: list[tuple[int, int]] = []
    for i in range(count):
        if i in done:
            continue
        if out and out[-1][1] == i and i % chunk:
            out[-1] = (out[-1][0], i + 1)
        else:
            out.append((i, i + 1))
    return out


def _progress(total: int, desc: str, enabled: bool):
    """A tqdm bar over ``total`` scenarios (disabled when not ``enabled`` or nothing to do)."""
    from tqdm import tqdm

    return tqdm(
        total=total, unit="scenario", desc=desc, smoothing=0.1, disable=not enabled or total == 0
    )


def validate(cfg: EvaluationConfig) -> list[str]:
    """Validate a run against its model before any work: EvaluationError for an unknown experiment
    or test scenarios drawn with the seed of any dataset behind the model (its own, or that of a
    checkpoint it was fine-tuned from: they must be disjoint from training), CheckpointError for
    an unusable model or one of another scenario, InputError if the scenario's horizons exceed the
    model's context. Returns warnings (a model that does not
    record its training seed: disjointness unchecked)."""
    from tradespace.model.checkpoint import load

    if cfg.experiment not in EXPERIMENTS:
        raise EvaluationError(
            f"unknown experiment {cfg.experiment!r}; expected one of {', '.join(EXPERIMENTS)}"
        )
    ckpt = load(cfg.model_dir, scenario=SCENARIO_OF[cfg.experiment])
    table = scenarios.spec(SCENARIO_OF[cfg.experiment])
    ckpt.config.check_horizon(
        max(table.horizons), table.dt, what=f"{cfg.model_dir}: the scenario's longest horizon"
    )
    if not ckpt.training_seeds:
        return [f"{cfg.model_dir} does not record its training seed; disjointness unchecked"]
    if cfg.seed in ckpt.training_seeds:
        raise EvaluationError(
            f"--seed {cfg.seed} is a training seed of {cfg.model_dir} (its data or that of a "
            f"checkpoint it was fine-tuned from: {', '.join(map(str, ckpt.training_seeds))}); test "
            f"scenarios must be disjoint from training: pick another seed (default {DEFAULT_SEED})"
        )
    return []


def run(cfg: EvaluationConfig) -> EvaluationResult:
    """Evaluate (or resume) ``cfg.experiment`` into ``cfg.out``: chunks, checks, results.json, figures.
    The run is first validated (:func:`check`); its warnings lead the result's notes."""
    warnings = validate(cfg)
    source, debris_info, pool = _source(cfg)  # a bad catalog is refused before anything is written
    with output_directory(cfg.out) as out:  # writable, and ours alone while the run lasts
        return _run(cfg, _make_dirs(out), warnings, source, debris_info, pool)


def _run(
    cfg: EvaluationConfig,
    out: Path,
    warnings: list[str],
    source: ScenarioSource,
    debris_info: dict[str, Any] | None,
    pool: dict[str, np.ndarray] | None,
) -> EvaluationResult:
    from tradespace.evaluation import figures

    manifest = _pin_manifest(cfg, out, source, debris_info)
    records, work = _load_chunks(out)
    solved = _solve_missing(cfg, out, source, records, work)
    recs = [records[i] for i in range(cfg.count)]
    checks, notes = _run_checks(cfg, out, source, recs)
    summary = summarize(
        recs, cfg.experiment, checks, _summary_meta(cfg, manifest, work, debris_info)
    )
    files = figures.write_all(
        recs,
        summary,
        out,
        pool=pool,
        targets=[t.to_dict() for t in source.targets] if pool is not None else None,
    )
    _write_json(
        out / "results.json",
        {"manifest": manifest, "summary": summary, "figures": [p.name for p in files]},
    )
    page = figures.write_html(recs, summary, results_markdown(summary), files, out / "report.html")
    return EvaluationResult(
        summary, out, [out / "results.json", *files, page], solved, warnings + notes
    )


def _make_dirs(out: Path) -> Path:
    """Create ``out/chunks`` and ``out/checks`` (EvaluationError if impossible)."""
    for d in (out / "chunks", out / "checks"):
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise EvaluationError(f"--out {out}: cannot create {d} ({exc.strerror})") from None
    return out


def _source(
    cfg: EvaluationConfig,
) -> tuple[ScenarioSource, dict[str, Any] | None, dict[str, np.ndarray] | None]:
    """The scenario source; for debris also its catalog entries and the filtered catalog's arrays
    (:func:`tradespace.evaluation.sources.debris_source`, whose CatalogError passes through)."""
    if cfg.experiment != "debris":
        return ScenarioSource(cfg.experiment, cfg.seed), None, None
    if cfg.catalog is None:
        raise EvaluationError("the debris experiment needs --catalog FILE (TLE/3LE or OMM)")
    return debris_source(cfg.catalog, cfg.seed)


def _pin_manifest(
    cfg: EvaluationConfig, out: Path, source: ScenarioSource, debris_info: dict[str, Any] | None
) -> dict[str, Any]:
    """Write ``out/manifest.json`` (and, for debris, ``debris_targets.json``) and return the manifest.

    The pinned entries (format, experiment, seed, model weights, catalog and debris targets) must
    equal those of an existing manifest (resume); count is the largest requested so far.
    """
    from tradespace.atomic import file_sha256

    pinned = {
        "format": FORMAT,
        "version": VERSION,
        "experiment": cfg.experiment,
        "seed": cfg.seed,
        "model_sha256": file_sha256(Path(cfg.model_dir) / "model.safetensors"),
        "fidelity": cfg.fidelity,
    }
    if debris_info is not None:
        pinned["catalog_sha256"] = debris_info["catalog_sha256"]
        pinned["debris_targets"] = [t.norad_id for t in source.targets]
    manifest_path = out / "manifest.json"
    old = _read_json(manifest_path) if manifest_path.exists() else None
    if manifest_path.exists() and old is None:
        raise EvaluationError(f"{manifest_path}: unreadable; not an evaluation directory")
    if old is not None:
        _check_pinned(old, pinned, out)
    manifest = {
        **pinned,
        "model_path": str(cfg.model_dir),
        "count": max(cfg.count, (old or {}).get("count", 0)),
    }
    _write_json(manifest_path, manifest)
    if debris_info is not None:
        _write_json(out / "debris_targets.json", [t.to_dict() for t in source.targets])
    return manifest


def _check_pinned(old: dict[str, Any], pinned: dict[str, Any], out: Path) -> None:
    """EvaluationError naming the first pinned entry in which ``old`` differs from ``pinned``."""
    for key, value in pinned.items():
        was = old.get(key, _BEFORE_PINNED.get(key))
        if was != value:
            shown = (
                "the debris targets" if key == "debris_targets" else f"{key} {was!r}, not {value!r}"
            )
            raise EvaluationError(f"{out} holds another evaluation ({shown}); use another --out")


def _load_chunks(out: Path) -> tuple[dict[int, dict], _Work]:
    """Records by index from the readable chunk files in ``out/chunks``, and their worker time."""
    records: dict[int, dict] = {}
    work = _Work()
    for path in sorted((out / "chunks").glob("*.json")):
        doc = _read_json(path)
        if doc is None:
            continue
        for r in doc["records"]:
            records[int(r["index"])] = r
        work.add(float(doc.get("elapsed_s", 0.0)), len(doc["records"]))
    return records, work


def _solve_missing(
    cfg: EvaluationConfig, out: Path, source: ScenarioSource, records: dict[int, dict], work: _Work
) -> int:
    """Solve the indices below ``cfg.count`` not in ``records``, chunk by chunk in parallel: each
    finished chunk is written to ``out/chunks`` and added to ``records`` and ``work``. Returns the
    number of scenarios solved."""
    from tradespace.parallel import run_tasks

    missing = _missing_ranges(set(records), cfg.count, cfg.chunk_size)
    tasks = [ChunkTask(source, a, b, str(cfg.model_dir), cfg.fidelity) for a, b in missing]
    solved = 0
    with _progress(
        sum(b - a for a, b in missing), f"evaluate {cfg.experiment}", cfg.progress
    ) as bar:
        for res in run_tasks(run_chunk, tasks, workers=cfg.workers, scheduler=cfg.scheduler):
            _write_json(
                out / "chunks" / f"{res.start:06d}-{res.stop:06d}.json",
                {
                    "start": res.start,
                    "stop": res.stop,
                    "elapsed_s": res.elapsed_s,
                    "records": res.records,
                },
            )
            for r in res.records:
                records[int(r["index"])] = r
            work.add(res.elapsed_s, len(res.records))
            solved += len(res.records)
            bar.update(len(res.records))
    return solved


def _run_checks(
    cfg: EvaluationConfig, out: Path, source: ScenarioSource, recs: list[dict]
) -> tuple[list[dict], list[str]]:
    """Run the checks still missing on the first K converged ART-SCP scenarios (K = cfg.monte_carlo,
    cfg.nonlinear), each merged into ``out/checks/<index>.json``. Returns the check results that
    enter the summary and one note per check whose re-solve did not converge."""
    from tradespace.parallel import run_tasks

    conv = [r["index"] for r in recs if r["status"] == "ok" and r["art_scp"]["converged"]]
    controls = {r["index"]: r["art_scp"].get("controls_mps") for r in recs if r["status"] == "ok"}
    states = {r["index"]: r["art_scp"].get("scvx_state") for r in recs if r["status"] == "ok"}
    want_mc, want_nl = set(conv[: cfg.monte_carlo]), set(conv[: cfg.nonlinear])
    checks: dict[int, dict] = {}
    check_tasks = []
    for i in sorted(want_mc | want_nl):
        have = _read_json(out / "checks" / f"{i:06d}.json") or {"index": i}
        checks[i] = have
        need_mc, need_nl = (
            i in want_mc and not _has_monte_carlo(have, cfg.mc_samples),
            i in want_nl and "closure_rounds" not in have and "nonlinear_error" not in have,
        )
        if need_mc or need_nl:
            check_tasks.append(
                CheckTask(
                    source,
                    i,
                    str(cfg.model_dir),
                    need_mc,
                    need_nl,
                    cfg.fidelity,
                    controls[i],
                    states[i],
                    cfg.mc_samples,
                )
            )
    with _progress(len(check_tasks), "checks", cfg.progress) as bar:
        for res in run_tasks(run_check, check_tasks, workers=cfg.workers, scheduler=cfg.scheduler):
            merged = {**checks[res["index"]], **res}
            _write_json(out / "checks" / f"{res['index']:06d}.json", merged)
            checks[res["index"]] = merged
            bar.update(1)
    return _used_checks(checks, want_mc, want_nl), _check_notes(checks)


def _has_monte_carlo(check: dict, samples: int) -> bool:
    """Whether a check record holds both Monte Carlo checks at ``samples`` samples (a resumed run
    with another ``--mc-samples`` redoes them)."""
    return all(
        check.get(k, {}).get("n_samples") == samples for k in ("monte_carlo", "monte_carlo_sources")
    )


def _used_checks(checks: dict[int, dict], want_mc: set[int], want_nl: set[int]) -> list[dict]:
    """Per wanted index (sorted): {"index", "monte_carlo"?, "monte_carlo_sources"?, "nonlinear"?,
    "nonlinear_open"?, "closure_rounds"?, "nonlinear_error"?}, only the checks asked for."""
    use = []
    wanted = (
        ("monte_carlo", want_mc),
        ("monte_carlo_sources", want_mc),
        ("nonlinear", want_nl),
        ("nonlinear_open", want_nl),
        ("closure_rounds", want_nl),
        ("nonlinear_error", want_nl),
    )
    for i in sorted(want_mc | want_nl):
        c = checks[i]
        use.append({"index": i, **{k: c[k] for k, want in wanted if i in want and k in c}})
    return use


def _check_notes(checks: dict[int, dict]) -> list[str]:
    """A note for every checked scenario whose re-solved ART-SCP did not converge."""
    return [
        f"check of scenario {i}: the re-solved ART-SCP did not converge (not reproducible)"
        for i, c in sorted(checks.items())
        if not c.get("converged", True)
    ]


def _summary_meta(
    cfg: EvaluationConfig, manifest: dict[str, Any], work: _Work, debris_info: dict[str, Any] | None
) -> dict[str, Any]:
    """The run's entries at the head of the summary: seed, count, model, bins, worker time, debris."""
    meta = {
        "seed": cfg.seed,
        "count": cfg.count,
        "model": str(cfg.model_dir),
        "model_sha256": manifest["model_sha256"],
        "fidelity": cfg.fidelity,
        "c1_bins": [list(b) for b in C1_BINS],
        "worker_seconds_per_scenario": work.seconds / work.scenarios if work.scenarios else None,
    }
    if debris_info is not None:
        meta["debris"] = debris_info
    return meta
