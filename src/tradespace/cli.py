"""The ``tradespace`` command line: parsing, printing and exit codes; the work is in the package.

Every user mistake (a malformed number, e ≥ 1, an unknown option, a horizon the model cannot
see) ends in one line on stderr and exit code 2: argparse's own errors, and every
:class:`tradespace.errors.TradespaceError` the package raises. A traceback means a bug in
tradespace, never in the input.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Callable, NoReturn, Sequence

import numpy as np

from tradespace import __version__
from tradespace.atomic import atomic_write_text, output_directory
from tradespace.errors import TradespaceError

EXIT_USAGE = 2
MAX_STEPS = 500  # a horizon beyond this is a typo, not a mission: refuse it instead of running for hours


class CliError(TradespaceError):
    """A combination of options that makes no sense (one line, exit code 2)."""


# ----- argument parsing helpers ------------------------------------------------------------------

def parse_floats(text: str, count: int, what: str) -> np.ndarray:
    """Parse ``count`` comma-separated finite numbers, or raise CliError naming ``what``."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != count:
        raise CliError(f"{what}: expected {count} comma-separated numbers, got {len(parts)} in {text!r}")
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise CliError(f"{what}: not a list of numbers: {text!r}") from None
    if not np.all(np.isfinite(values)):
        raise CliError(f"{what}: numbers must be finite, got {text!r}")
    return values


def parse_elements(text: str, what: str):
    """Orbital elements from 'a_km,e,i_deg,raan_deg,argp_deg,M_deg' for option ``what``: InputError
    if not an orbit, or not one the models can fly (perigee, apogee, equatorial; refused even with
    --force, which is for extrapolation, not for impossible orbits)."""
    from tradespace.orbits import OrbitalElements, check_physical

    values = parse_floats(text, 6, f"{what} (a_km,e,i_deg,raan_deg,argp_deg,M_deg)")
    return check_physical(OrbitalElements.from_degrees(*values), what)


def number(kind: Callable[[str], float | int], what: str, low: float = 0.0, high: float = np.inf,
           low_inclusive: bool = False) -> Callable[[str], float | int]:
    """An argparse type: a finite number of ``kind`` above ``low`` (or at it) and at most ``high``."""

    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be {'an integer' if kind is int else 'a number'}, "
                                             f"got {text!r}") from None
        if not np.isfinite(value) or value > high or value < low or (value == low and not low_inclusive):
            rule = (f"between {low:g} and {high:g}" if np.isfinite(high)
                    else f">= {low:g}" if low_inclusive else f"a finite number > {low:g}")
            raise argparse.ArgumentTypeError(f"{what} must be {rule}, got {text!r}")
        return value

    return convert


def positive(kind: Callable[[str], float | int], what: str) -> Callable[[str], float | int]:
    """An argparse type: a finite positive number of the given kind."""
    return number(kind, what)


def non_negative_int(what: str) -> Callable[[str], int]:
    """An argparse type: an integer ≥ 0."""
    return number(int, what, low_inclusive=True)


def hours(what: str) -> Callable[[str], float]:
    """An argparse type: a positive, finite number of hours, returned in seconds."""
    convert = positive(float, what)
    return lambda text: convert(text) * 3600.0


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (no usage dump), exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _shipped(scenario: str) -> Path:
    from tradespace.model.checkpoint import shipped  # imported when needed: it brings torch

    return shipped(scenario)


def load_model(path, scenario: str):
    """The checkpoint in ``path`` (default: the shipped model of ``scenario``), trained for ``scenario``."""
    from tradespace.model.checkpoint import load

    return load(_shipped(scenario) if path is None else path, scenario=scenario)


def warn(messages: list[str], consequence: str = "results are extrapolation") -> None:
    for msg in messages:
        print(f"tradespace: warning: {msg}; {consequence}", file=sys.stderr)


def print_json(obj, **kw) -> int:
    """``obj`` as strict JSON on stdout: a value that does not exist (NaN) is null."""
    from tradespace import jsonio

    sys.stdout.write(jsonio.dumps(obj, **kw) + "\n")
    return 0


# ----- commands ----------------------------------------------------------------------------------

def cmd_drift(args: argparse.Namespace) -> int:
    """Free drift of a deputy about a chief with the J2 STM (a demo of the dynamics layer)."""
    from tradespace import roe, scenarios
    from tradespace.dynamics import discretize

    chief = scenarios.LEO_CHIEF if args.chief is None else parse_elements(args.chief, "--chief")
    if args.initial_roe is not None:
        x0 = parse_floats(args.initial_roe, 6, "--initial-roe (a·ROE, m)")
    else:
        rtn = (scenarios.LEO_INITIAL_RTN.nominal_rtn if args.initial_rtn is None
               else parse_floats(args.initial_rtn, 6, "--initial-rtn (R,T,N m; vR,vT,vN m/s)"))
        x0 = chief.a * roe.from_rtn(chief, rtn, args.kind)
    lin = discretize(chief, dt=args.dt, n_steps=args.steps, kind=args.kind, j2=not args.no_j2)
    x = lin.propagate(x0)
    rtn_traj = np.einsum("kij,kj->ki", lin.psi, x)
    if args.json:
        return print_json({"kind": args.kind, "dt_s": lin.dt, "t_s": lin.t.tolist(), "roe_m": x.tolist(),
                           "rtn": rtn_traj.tolist()})
    print(f"free drift, {args.kind} ROE, {'J2' if not args.no_j2 else 'Keplerian'} STM, "
          f"dt = {lin.dt:g} s, {lin.n_steps} steps")
    print(f"{'t [min]':>9} {'R [km]':>10} {'T [km]':>10} {'N [km]':>10}   a·ROE [m]")
    stride = max(1, lin.n_steps // 12)
    for k in list(range(0, lin.n_steps, stride)) + ([lin.n_steps - 1] if (lin.n_steps - 1) % stride else []):
        r = rtn_traj[k, :3] / 1e3
        print(f"{lin.t[k] / 60:9.1f} {r[0]:10.3f} {r[1]:10.3f} {r[2]:10.3f}   "
              + " ".join(f"{v:9.1f}" for v in x[k]))
    return 0


SOLVE_METHODS = {"cvx": "cvx", "scp": "cvx_scp", "art": "art", "art-scp": "art_scp"}  # CLI name → pipeline's


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve one sampled instance of a scenario: the convex relaxation (cvx), SCvx* from it (scp),
    the ART rollout of the shipped model (art), or SCvx* from the rollout (art-scp)."""
    from tradespace import scenarios
    from tradespace.mission import pipeline

    ckpt = load_model(args.model, args.scenario) if args.method.startswith("art") else None
    problem = scenarios.sample(args.scenario, seed=args.seed, index=args.index, n_steps=args.steps)
    if ckpt is not None:
        ckpt.config.check_horizon(problem.n_steps, problem.dt, what="--steps")
    (o,), _ = pipeline.run([problem], ckpt, art_scp=args.method == "art-scp", cvx_scp=args.method == "scp",
                           fidelity=args.fidelity)
    if o.error:
        raise CliError(f"scenario {args.scenario} index {args.index}: {o.error}")
    name = SOLVE_METHODS[args.method]
    shown = args.method if o.result(name) is not None else "cvx"  # CVX failed: nothing after it ran
    sol, c1 = getattr(o, SOLVE_METHODS[shown]), o.result(SOLVE_METHODS[shown]).c1
    if args.json:
        return print_json({"scenario": args.scenario, "seed": args.seed, "index": args.index,
                           "n_steps": problem.n_steps, "tof_s": problem.tof, "problem": problem.to_dict(),
                           **sol.to_dict(), "method": shown, "violations": c1})
    print(f"scenario {args.scenario}  seed {args.seed}  index {args.index}  N = {problem.n_steps}  "
          f"flight time {problem.tof / 3600:.2f} h  ({problem.kind} ROE)")
    print(f"method    {shown}")
    print(f"status    {sol.status}" + (f"  (converged after {sol.iterations} iterations)" if sol.converged else
                                       f"  ({sol.iterations} iterations)" if args.method == "scp" else ""))
    print(f"cost      {sol.cost:.4f} m/s  (Σ‖Δv‖)")
    print(f"violations c1 = {'n/a (no trajectory)' if c1 is None else c1} of {len(o.safety.steps)} "
          "constrained maneuvers")
    print(f"runtime   {sol.runtime_s * 1e3:.1f} ms")
    return 0


def cmd_dataset_generate(args: argparse.Namespace) -> int:
    """Generate (or resume) a dataset: CVX and CVX-initialized SCvx* for each sampled instance."""
    from tradespace import dataset

    report = dataset.generate(args.scenario, args.count, args.out, seed=args.seed, workers=args.workers,
                              scheduler=args.scheduler, shard_size=args.shard_size, progress=not args.quiet,
                              fidelity=args.fidelity, chiefs=args.chiefs)
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    failed = ", ".join(f"{k}: {v}" for k, v in sorted(report.failed.items())) or "none"
    print(f"{report.out}: {report.done_shards}/{report.total_shards} shards, {report.kept} instances kept "
          f"(SCP converged); not kept by status: {failed}; {report.elapsed_s:.1f} s")
    return 0


def cmd_dataset_aggregate(args: argparse.Namespace) -> int:
    """Relabel a dataset with a model's own refinements (data aggregation): each instance's SCP label
    becomes the cheaper converged of the stored CVX-SCP one and SCvx* from the model's rollout."""
    from tradespace import dataset
    from tradespace.model.aggregate import aggregate

    report = aggregate(args.data, args.model, args.out, workers=args.workers, scheduler=args.scheduler,
                       progress=not args.quiet)
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    labels = dataset.info(report.out)["label_from"]
    print(f"{report.out}: {report.done_shards}/{report.total_shards} shards of {args.data} relabelled with "
          f"{args.model}; labels refined from CVX {labels.get('cvx', 0)}, from ART {labels.get('art', 0)}; "
          f"{report.elapsed_s:.1f} s")
    return 0


def cmd_dataset_info(args: argparse.Namespace) -> int:
    """Summarize a dataset: counts, failures by status, horizons, c_1 histogram, costs."""
    from tradespace import dataset

    summary = dataset.info(args.dir)
    if args.json:
        return print_json(summary)
    chiefs = f"{summary['chiefs']} chiefs, " if summary["scenario"] == "elliptic" else ""  # LEO has one chief
    print(f"{summary['directory']}: scenario {summary['scenario']}, seed {summary['seed']}, "
          f"labels solved on {summary['fidelity']}, {chiefs}"
          f"{summary['instances']} instances kept of {summary['attempted']} attempted "
          f"({summary['requested']} requested, {summary['shards']} shards)")
    if summary["aggregated"]:
        agg = summary["aggregated"]
        print(f"  aggregated: {agg['data']} relabelled with {agg['model']} (weights {agg['weights_sha256'][:12]}…); "
              f"SCP labels refined from {summary['label_from']}")
    print(f"  not kept by status: {summary['failed'] or 'none'}")
    print(f"  splits: {summary['splits']}")
    print(f"  horizon N: {summary['n_steps']}")
    print(f"  CVX c1 histogram: {summary['cvx_c1']}")
    for key, label in [("cvx_cost_mps", "CVX cost"), ("scp_cost_mps", "SCP cost"),
                       ("scp_minus_cvx_cost_mps", "SCP − CVX"), ("scp_iterations", "SCP iterations")]:
        st = summary[key]
        if st:
            print(f"  {label:15s} mean {st['mean']:.4g}  median {st['median']:.4g}  min {st['min']:.4g}  "
                  f"max {st['max']:.4g}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train an ART model on a dataset directory (seeded; --resume continues after a kill)."""
    from tradespace.model.train import train

    selector = None
    if args.select_every is not None:
        from tradespace.evaluation.selection import Selector

        selector = Selector(args.select_count, args.fidelity, log=lambda line: print(line, file=sys.stderr))
    res = train(args.data, args.out, preset_name=args.preset, device=args.device, max_steps=args.max_steps,
                resume=args.resume, seed=args.seed, progress=not args.quiet, decay_from=args.lr_decay_from,
                select_every=args.select_every, selector=selector, zem=args.zem, init=args.init, lr=args.lr)
    print(f"{res.out}: {res.steps} steps, train loss {res.train_loss:.4f}, validation loss {res.val_loss:.4f}, "
          f"{res.n_params / 1e6:.2f} M parameters, {res.wall_s / 60:.1f} min; loss curves in {res.out / 'loss.png'}")
    if res.selection is not None:
        b = res.selection
        print(f"selected: step {b['step']}, score {b['score']:.3f} (ART-SCP success {b['art_scp_success']:.0%}, "
              f"ART Δv error {b['dv_error']:.1%}, CVX's {b['dv_error_cvx']:.1%}, ART c₁ {b['art_c1']:.2f})")
    return 0


def target_from_args(args: argparse.Namespace):
    """(name, mean elements, epoch ISO UTC or None, frame) of the target: --target, or --catalog with
    --object; (None, None, None, "GCRF") if neither."""
    if args.catalog is not None:
        from tradespace.mission.catalog import find_object, read_catalog

        if args.object is None:
            raise CliError("--catalog needs --object NAME_OR_NORAD_ID to pick the target")
        entry = find_object(read_catalog(args.catalog), args.object)
        return (f"{entry.name or 'object'} (NORAD {entry.norad_id}, epoch {entry.epoch})", entry.elements,
                entry.epoch, "TEME")
    if args.object is not None:
        raise CliError("--object needs --catalog FILE")
    if args.target is None:
        return None, None, None, "GCRF"
    return f"target {args.target}", parse_elements(args.target, "--target"), None, "GCRF"


def start_from_args(args: argparse.Namespace, chief):
    """The servicer's :class:`tradespace.scenarios.Start` from --initial-elements/--initial-roe/
    --initial-rtn (about ``chief``; None: a sweep's many targets); none given: the representative
    scenario's (:meth:`tradespace.scenarios.TradeScenario.start`)."""
    from tradespace import scenarios
    from tradespace.dynamics import discretize

    if args.initial_elements is not None:
        v = parse_floats(args.initial_elements, 6, "--initial-elements (δa m; δe; δi, δΩ, δω, δM deg)")
        return scenarios.Start("elements", (v[0], v[1], *np.radians(v[2:])))
    if args.initial_roe is not None:
        return scenarios.Start("eroe", tuple(parse_floats(args.initial_roe, 6, "--initial-roe (a·eROE, m)")))
    if args.initial_rtn is not None:
        rtn = parse_floats(args.initial_rtn, 6, "--initial-rtn (R,T,N m; vR,vT,vN m/s)")
        psi0 = discretize(chief, scenarios.ELLIPTIC.dt, 2, scenarios.ELLIPTIC.kind).psi[0]
        return scenarios.Start("eroe", tuple(np.linalg.solve(psi0, rtn)))
    return scenarios.REPRESENTATIVE.start(chief)


def final_from_args(args: argparse.Namespace) -> np.ndarray:
    """The terminal waypoint (RTN, m and m/s) from --final-rtn."""
    return parse_floats(args.final_rtn, 6, "--final-rtn (R,T,N m; vR,vT,vN m/s)")


def flight_times(args: argparse.Namespace) -> tuple[float, float]:
    """--tof-min and --tof-max in s, defaulting to the representative scenario's 4.16 .. 6.0 h."""
    from tradespace import scenarios

    lo, hi = scenarios.REPRESENTATIVE.tof_h
    return (lo * 3600 if args.tof_min is None else args.tof_min), (hi * 3600 if args.tof_max is None else args.tof_max)


def cmd_pareto(args: argparse.Namespace) -> int:
    """The Δv–flight-time trade for one target: CVX, ART (one batched pass), and with refinement
    ART-SCP and CVX-SCP per flight time; a table, JSON, figures and an HTML report. With no
    arguments: the paper's representative scenario with the shipped elliptic model."""
    from tradespace import plotting
    from tradespace.mission import pareto, report

    name, chief, epoch, frame = target_from_args(args)
    rep = pareto.representative()
    chief = rep.chief if chief is None else chief
    x0, xf_rtn = start_from_args(args, chief).x0(chief), final_from_args(args)
    if args.epoch is not None:
        from tradespace.mission.export import parse_epoch

        epoch = parse_epoch(args.epoch, "--epoch").isot + "Z"
    spec = pareto.TradeSpec(chief, x0, xf_rtn, *flight_times(args), args.count, name=name or rep.name,
                            epoch_utc=epoch, frame=frame)
    ckpt = load_model(args.model, "elliptic")
    warn(pareto.check(spec, ckpt, args.force))
    with output_directory(args.out) as out:  # checked writable before the study, ours alone while it runs
        result = pareto.run(spec, ckpt, refine=args.refine, model_name=str(args.model or _shipped("elliptic")),
                            force=args.force, fidelity=args.fidelity, osculating=args.osculating,
                            side_tasks=(plotting.import_libraries,))  # imported while the workers refine
        text = report.json_text(result)  # serialized before any file is written: no new figures beside an old report
        figs, plots = report.render(result, out)
        atomic_write_text(out / "pareto.json", text)
        html = report.write_html(result, figs, out / "report.html", plots)
        exported = _export_cheapest(result, out, args) if args.export else []
    if args.json:
        return print_json(result.to_dict())
    print(f"{spec.name}: a = {chief.a / 1e3:.1f} km, e = {float(chief.e):.4f}; {len(result.points)} flight times, "
          f"{'refined with SCvx*' if args.refine else 'no refinement'}")
    print(report.text_table(result))
    for line in report.summary_lines(result):
        print(line)
    print(f"report: {html}  (figures and pareto.json beside it)")
    if exported:
        print("export: " + ", ".join(str(f) for f in exported))
    return 0


def _export_cheapest(result, out: Path, args: argparse.Namespace) -> list[Path]:
    """``pareto --export``: the cheapest passively safe refined trajectory of the study, exported
    (OEM and maneuver plan) into ``out/export``."""
    from tradespace.mission import export

    best = result.cheapest()
    if best is None:
        raise CliError("--export: no refined trajectory of the study is passively safe; nothing to export")
    choice, epoch = export.prepare(out / "pareto.json", best[0].tof_h, best[1].replace("_", "-"))
    target = out / "export"
    target.mkdir(exist_ok=True)
    return export.export(choice, epoch, target, args.export_step)


def cmd_export(args: argparse.Namespace) -> int:
    """Export one trajectory of a saved pareto.json for other tools: the servicer's and the target's
    ephemerides as CCSDS OEM (KVN and XML, GCRF, UTC) flown through two-body + J2, and the maneuver
    plan (maneuvers.csv: UTC epoch, Δv in RTN and GCRF, m/s)."""
    from tradespace.mission import export

    choice, epoch = export.prepare(args.file, args.tof / 3600, args.method, args.epoch)  # before any directory
    with output_directory(args.out) as out:
        files = export.export(choice, epoch, out, args.step)
    for f in files:
        print(f)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """Rank the targets of a catalog by the Δv ART predicts over a range of flight times (same
    relative boundary conditions for every target); parallel over targets; CSV and a plot."""
    from tradespace.mission.catalog import filter_entries, read_catalog
    from tradespace.mission.sweep import SweepSpec, check, plot, sweep, write_csv, write_html

    if args.initial_rtn is not None:
        raise CliError("--initial-rtn depends on the target's orbit; a sweep takes --initial-elements or --initial-roe")
    model_dir = Path(args.model) if args.model else _shipped("elliptic")
    ckpt = load_model(model_dir, "elliptic")
    a_range = tuple(args.a_range) if args.a_range else ckpt.trained_range.a_km
    e_range = tuple(args.e_range) if args.e_range else ckpt.trained_range.e
    for what, (lo, hi) in (("--a-range", a_range), ("--e-range", e_range)):
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
            raise CliError(f"{what}: need LOW < HIGH, got {lo:g} {hi:g}")
    catalog = read_catalog(args.catalog)
    entries = filter_entries(catalog.entries, a_range_m=(a_range[0] * 1e3, a_range[1] * 1e3), e_range=e_range,
                             name_pattern=args.name)[: args.limit]
    if not entries:
        raise CliError(f"no target in {args.catalog} matches a in {a_range[0]:g}..{a_range[1]:g} km, "
                       f"e in {e_range[0]:g}..{e_range[1]:g}" + (f", name {args.name!r}" if args.name else ""))
    spec = SweepSpec(start_from_args(args, None), final_from_args(args), *flight_times(args), args.count, refine=args.refine,
                     fidelity=args.fidelity)
    warn(check(spec, ckpt, a_range, e_range, entries, args.force))
    malformed = [e for e in catalog.errors if e.kind == "malformed"]
    for err in malformed[:5]:
        print(f"tradespace: skipped {args.catalog}:{err.line}: {err.reason}", file=sys.stderr)
    others = len(catalog.errors) - min(len(malformed), 5)
    if others:
        print(f"tradespace: skipped {others} {'more ' if malformed else ''}records (malformed, superseded element sets, "
              f"or orbits the models cannot fly; all listed in {args.out}/skipped.txt)", file=sys.stderr)
    with output_directory(args.out) as out:
        skipped = out / "skipped.txt"
        if catalog.errors:
            atomic_write_text(skipped, "".join(f"{args.catalog}:{e.line}: {e.reason}\n" for e in catalog.errors))
        else:
            skipped.unlink(missing_ok=True)  # an earlier sweep's list describes another run
        result = sweep(entries, spec, str(model_dir), workers=args.workers, scheduler=args.scheduler,
                       progress=not args.quiet, precision=args.precision)
        csv_path = write_csv(result, out / "sweep.csv")
        png = plot(result, out / "sweep.png")
        page = write_html(result, png, out / "sweep.html")
    print(f"{len(result.targets)} targets from {args.catalog} ({catalog.format}, {len(catalog.entries)} read, "
          f"{len(catalog.errors)} skipped) × {len(result.targets[0].tof_h) if result.targets else 0} flight times "
          f"in {result.elapsed_s:.1f} s on {result.workers}")
    print(f"{'rank':>4} {'NORAD':>6} {'name':24s} {'a [km]':>8} {'e':>7} {'best Δv':>8} {'at t_f':>7}")
    for rank, t in enumerate(result.targets[: args.show], 1):
        dv, tof = t.best()
        print(f"{rank:4d} {t.norad_id:6d} {t.name[:24]:24s} {t.a_km:8.1f} {t.e:7.4f} {dv:8.3f} {tof:6.2f}h"
              + ("" if t.status == "ok" else f"  {t.status}"))
    print(f"ranking: {csv_path}; plot: {png}; interactive: {page}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """The paper's RQ1/RQ2 experiments: CVX-SCP against ART-SCP on test scenarios disjoint from
    training (leo, elliptic, or debris: catalog objects as chiefs); resumable, per-c1-bin summary,
    results.json and figures."""
    from tradespace.evaluation import SCENARIO_OF, EvaluationConfig, results_markdown, run

    if args.experiment == "debris" and args.catalog is None:
        raise CliError("--experiment debris needs --catalog FILE (TLE/3LE or OMM catalog of the debris objects)")
    if args.experiment != "debris" and args.catalog is not None:
        raise CliError(f"--catalog is for --experiment debris, not {args.experiment}")
    model_dir = Path(args.model) if args.model else _shipped(SCENARIO_OF[args.experiment])
    cfg = EvaluationConfig(args.experiment, args.count, Path(args.out or f"tradespace-eval-{args.experiment}"),
                           model_dir, seed=args.seed, catalog=Path(args.catalog) if args.catalog else None,
                           workers=args.workers, scheduler=args.scheduler, monte_carlo=args.monte_carlo,
                           nonlinear=args.nonlinear, progress=not args.quiet, fidelity=args.fidelity)
    res = run(cfg)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    if args.json:
        return print_json(res.summary)
    print(results_markdown(res.summary), end="")
    per = res.summary.get("worker_seconds_per_scenario")
    print(f"\n{res.solved} scenarios solved now, {res.summary['scenarios'] - res.solved} from earlier chunks"
          + ("" if per is None else f"; {per:.2f} worker-s per scenario"))
    print(f"results: {res.out / 'results.json'}; figures: " + ", ".join(p.name for p in res.files[1:]))
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    """Fly the refined trajectories of a saved pareto.json (ART-SCP and CVX-SCP; --all: ART and CVX
    too), or one `tradespace solve --json` trajectory, through two-body + J2 from osculating states:
    per trajectory the terminal miss and the smallest drift margins. Exit code 0 when every flown
    trajectory is passively safe, 1 when one is not."""
    from tradespace.mission import verify

    done = verify.verify(verify.read(args.file, everything=args.all))
    if args.json:
        print_json([v.to_dict() for v in done])
    else:
        print(f"{'trajectory':<18} {'N':>3} {'miss m':>8} {'margin m':>9} {'KOZ margin m':>13}  result")
        for v in done:
            f = v.flown
            print(f"{v.trajectory.label:<18} {v.trajectory.problem.n_steps:>3} {f.terminal_miss_m:>8.2f} "
                  f"{f.min_drift_margin_m:>9.1f} {f.koz_margin_m:>13.1f}  {'safe' if v.safe else 'NOT SAFE' if v.trajectory.refined else 'enters (no safety claim)'}")
        refined = [v for v in done if v.trajectory.refined]
        bad = sum(not v.safe for v in refined)
        verdict = ("none claims passive safety (no refinement)" if not refined else
                   f"all {len(refined)} refined passively safe" if not bad else
                   f"{bad} of {len(refined)} refined enter a keep-out or approach sphere")
        print(f"{len(done)} flown through two-body + J2: {verdict}")
    return 0 if all(v.safe for v in done if v.trajectory.refined) else 1


def add_boundary_options(p: argparse.ArgumentParser) -> None:
    """--initial-roe | --initial-rtn and --final-rtn (pareto and sweep)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--initial-elements", metavar="DA,DE,DI,DRAAN,DARGP,DM",
                   help="servicer's initial mean elements minus the target's: δa in m, δe, then δi, δΩ, δω, δM in "
                        "degrees (default: the paper's representative start, whose offsets are δa −15697 m, δe "
                        "2.455e-4, δi 0.0191°, δΩ −0.0019°, δω −0.0610°, δM −1.716°: on its own target exactly "
                        "the a·eROE below, on any other target the same kind of approach)")
    g.add_argument("--initial-roe", metavar="X1,...,X6",
                   help="servicer's initial a·eROE, m: a·(δa, δλ, δex, δey, δix, δiy), the same numbers about any "
                        "target (the paper's representative: −15.1, −300, 53.1, −19.6, 3.05, −0.18 km)")
    g.add_argument("--initial-rtn", metavar="R,T,N,VR,VT,VN",
                   help="servicer's initial state in the target's RTN frame: m and m/s (instead of --initial-roe)")
    p.add_argument("--final-rtn", default="0,1500,0,0,0,0", metavar="R,T,N,VR,VT,VN",
                   help="terminal waypoint in the target's RTN frame: m and m/s (default 1.5 km along-track, at rest)")


def add_fidelity_option(p: argparse.ArgumentParser, default: str | None = "mean-j2", note: str = "default") -> None:
    """--fidelity linear|mean-j2 (solve, pareto, sweep, evaluate)."""
    p.add_argument("--fidelity", choices=["mean-j2", "linear"], default=default,
                   help="the model SCvx* refines on and c₁ is counted on: mean-j2, the exact secular-J2 relative "
                        f"motion ({note}), or linear, the paper's LTV model (datasets, ablations)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="tradespace", description=(
        "Rendezvous tradespace exploration: passively safe trajectories, Δv against flight time. "
        "Units: inputs state their units in each option's help; SI inside."))
    parser.add_argument("--version", action="version", version=f"tradespace {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("drift", help="free drift with the J2 relative dynamics (dynamics demo)",
                       description=cmd_drift.__doc__)
    p.add_argument("--chief", default=None, metavar="A_KM,E,I_DEG,RAAN_DEG,ARGP_DEG,M_DEG",
                   help="chief mean elements: a in km, angles in degrees (default: the paper's LEO chief)")
    p.add_argument("--kind", choices=["qns", "eroe"], default="qns", help="ROE set (default qns)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--initial-rtn", default=None, metavar="R,T,N,VR,VT,VN",
                   help="initial relative state in the chief RTN frame: m and m/s "
                        "(default: the LEO scenario's nominal start)")
    g.add_argument("--initial-roe", metavar="X1,...,X6", help="initial a·ROE in m (instead of --initial-rtn)")
    p.add_argument("--dt", type=positive(float, "--dt"), default=171.4, help="time step, s (default 171.4)")
    p.add_argument("--steps", type=positive(int, "--steps"), default=50, help="number of epochs (default 50)")
    p.add_argument("--no-j2", action="store_true", help="Keplerian STM instead of J2")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_drift)

    p = sub.add_parser("solve", help="solve one scenario instance (cvx or scp)", description=cmd_solve.__doc__)
    p.add_argument("--scenario", choices=["leo", "elliptic"], required=True, help="the paper's scenario")
    p.add_argument("--seed", type=non_negative_int("--seed"), default=0, help="sampler seed (default 0)")
    p.add_argument("--index", type=non_negative_int("--index"), default=0, help="instance index (default 0)")
    p.add_argument("--steps", type=number(int, "--steps", 2, MAX_STEPS, low_inclusive=True), default=None,
                   help="horizon N in steps of the scenario's Δt (default: the sampled one)")
    p.add_argument("--method", choices=["cvx", "scp", "art", "art-scp"], required=True,
                   help="cvx: convex relaxation without safety; scp: SCvx* from the CVX solution; art: the "
                        "transformer's rollout; art-scp: SCvx* from the rollout")
    p.add_argument("--model", default=None, help="checkpoint directory for art/art-scp (default: models/<scenario>)")
    p.add_argument("--json", action="store_true", help="full result as JSON (states m, controls m/s)")
    add_fidelity_option(p)
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("dataset", help="generate and inspect training datasets")
    dsub = p.add_subparsers(dest="dataset_command", metavar="ACTION", parser_class=_Parser, required=True)
    g = dsub.add_parser("generate", help="solve N instances (CVX + SCP), sharded and resumable",
                        description=cmd_dataset_generate.__doc__)
    g.add_argument("--scenario", choices=["leo", "elliptic"], required=True)
    g.add_argument("--count", type=positive(int, "--count"), required=True, help="number of instances (ids 0..N-1)")
    g.add_argument("--out", required=True, help="dataset directory (created; rerun to resume)")
    g.add_argument("--seed", type=non_negative_int("--seed"), default=0, help="sampler seed (default 0)")
    ex = g.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=positive(int, "--workers"), default=None,
                    help="local worker processes (default: all cores)")
    ex.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask distributed cluster instead")
    g.add_argument("--shard-size", type=positive(int, "--shard-size"), default=100,
                   help="instances per shard file (default 100)")
    g.add_argument("--fidelity", choices=["linear", "mean-j2"], default="linear",
                   help="the model the SCvx* labels are solved on: linear, the paper's LTV model with safety at its "
                        "30 drift samples (default; the shipped models' data), or mean-j2, the exact secular-J2 "
                        "model with safety on the dense drift epochs, as refinement uses")
    g.add_argument("--chiefs", choices=["grid", "continuous"], default="grid",
                   help="elliptic chiefs: grid, the paper's table (default), or continuous, drawn over the same "
                        "ranges without the grid (e half log-uniform: the near-circular orbits of catalogs)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=cmd_dataset_generate,
                   resume_hint="finished shards are saved in {out}; rerun the same command to resume")
    a = dsub.add_parser("aggregate", help="relabel a dataset with a model's ART-SCP (data aggregation)",
                        description=cmd_dataset_aggregate.__doc__)
    a.add_argument("--data", required=True, help="source dataset directory (tradespace dataset generate)")
    a.add_argument("--model", required=True, help="checkpoint directory whose rollouts warm-start the refinements")
    a.add_argument("--out", required=True, help="new dataset directory (created; rerun to resume)")
    ex = a.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=positive(int, "--workers"), default=None,
                    help="local worker processes (default: all cores)")
    ex.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask distributed cluster instead")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(func=cmd_dataset_aggregate,
                   resume_hint="finished shards are saved in {out}; rerun the same command to resume")
    i = dsub.add_parser("info", help="summary of a dataset", description=cmd_dataset_info.__doc__)
    i.add_argument("dir", help="dataset directory")
    i.add_argument("--json", action="store_true", help="machine-readable summary")
    i.set_defaults(func=cmd_dataset_info)

    p = sub.add_parser("train", help="train an ART model on a dataset", description=cmd_train.__doc__)
    p.add_argument("--data", required=True, help="dataset directory (tradespace dataset generate)")
    p.add_argument("--preset", choices=["cpu", "paper"], default="cpu", help="model and optimizer preset")
    p.add_argument("--out", required=True, help="checkpoint directory")
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    p.add_argument("--max-steps", type=positive(int, "--max-steps"), default=None,
                   help="optimizer steps (default: the preset's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--lr-decay-from", type=non_negative_int("--lr-decay-from"), default=None, metavar="STEP",
                   help="decay the learning rate linearly from STEP to a tenth of it at --max-steps "
                        "(default: constant after warm-up)")
    p.add_argument("--seed", type=non_negative_int("--seed"), default=0)
    p.add_argument("--init", metavar="DIR", default=None,
                   help="fine-tune this checkpoint (its network, weights and normalization) instead of starting "
                        "from random weights; give it again with --resume")
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (default: the preset's)")
    p.add_argument("--select-every", type=positive(int, "--select-every"), default=None, metavar="STEPS",
                   help="closed-loop model selection: every STEPS steps score the network on fixed validation "
                        "problems (ART-SCP failures + ART's Δv error against the refined cost) and keep the best "
                        "(default: keep the last network)")
    p.add_argument("--zem", action="store_true",
                   help="add the zero-effort miss T_k x_k - x_f (where the servicer would arrive with no more "
                        "burns, relative to the waypoint) to the model's observation")
    p.add_argument("--select-count", type=positive(int, "--select-count"), default=32, metavar="K",
                   help="validation problems of the closed-loop selection (default 32)")
    add_fidelity_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train, resume_hint="rerun with --resume to continue from the last checkpoint in {out}")

    p = sub.add_parser("pareto", help="Δv against flight time for one target (the main job)",
                       description=cmd_pareto.__doc__)
    tg = p.add_mutually_exclusive_group()
    tg.add_argument("--target", metavar="A_KM,E,I_DEG,RAAN_DEG,ARGP_DEG,M_DEG",
                    help="target mean elements: a in km, angles in degrees (default: the paper's representative "
                         "target a = 9500 km, e = 0.195)")
    tg.add_argument("--catalog", metavar="FILE", help="TLE/3LE or OMM (CSV, XML) catalog to pick the target from")
    p.add_argument("--object", metavar="NAME_OR_NORAD_ID", help="the catalog object (name, or NORAD id)")
    add_boundary_options(p)
    p.add_argument("--tof-min", type=hours("--tof-min"), default=None, metavar="H",
                   help="shortest flight time, hours (default 4.16)")
    p.add_argument("--tof-max", type=hours("--tof-max"), default=None, metavar="H",
                   help="longest flight time, hours (default 6.0; at most the model's context, 6.0 h)")
    p.add_argument("--count", type=positive(int, "--count"), default=6, metavar="B",
                   help="number of flight times, spread evenly (default 6)")
    p.add_argument("--refine", action=argparse.BooleanOptionalAction, default=True,
                   help="refine every ART and CVX trajectory with SCvx* (default: yes)")
    p.add_argument("--model", default=None, help="elliptic checkpoint directory (default: the shipped models/elliptic)")
    p.add_argument("--out", default="tradespace-pareto", help="directory for report.html, pareto.json and the "
                                                              "figures (default ./tradespace-pareto)")
    p.add_argument("--force", action="store_true", help="run even outside the model's trained range (with a warning)")
    p.add_argument("--json", action="store_true", help="print the JSON result (trajectories included) instead of the table")
    add_fidelity_option(p)
    p.add_argument("--epoch", metavar="ISO_UTC", default=None,
                   help="the epoch of the target's elements, UTC (e.g. 2022-01-22T13:23:06.236Z; default: the catalog "
                        "element set's epoch, none for --target); the export's ephemerides count from it")
    p.add_argument("--export", action="store_true",
                   help="also export the cheapest passively safe refined trajectory into OUT/export (CCSDS OEM and "
                        "maneuvers.csv; see `tradespace export`)")
    p.add_argument("--export-step", type=positive(float, "--export-step"), default=60.0, metavar="S",
                   help="ephemeris step for --export, s (default 60)")
    p.add_argument("--osculating", action=argparse.BooleanOptionalAction, default=True,
                   help="fly every refined trajectory through two-body + J2 from osculating states, re-solve it once "
                        "on the flown offsets where the flight shows the model's error (the osculating closure), and "
                        "report its terminal miss and drift margins, m (default: yes; about 0.5 s each, plus a warm "
                        "SCvx* per closure round)")
    p.set_defaults(func=cmd_pareto)

    p = sub.add_parser("sweep", help="rank catalog targets by predicted Δv over flight time",
                       description=cmd_sweep.__doc__)
    p.add_argument("--catalog", required=True, metavar="FILE", help="TLE/3LE text or OMM (CSV, XML) catalog")
    p.add_argument("--a-range", nargs=2, type=float, metavar=("KM", "KM"),
                   help="keep targets with LOW < a < HIGH, km (default: the trained range 6500 11000)")
    p.add_argument("--e-range", nargs=2, type=float, metavar=("E", "E"),
                   help="keep targets with LOW < e < HIGH (default: the trained range 0.001 0.35)")
    p.add_argument("--name", metavar="PATTERN", help="keep names matching a glob, case-insensitive (e.g. '*DEB*')")
    p.add_argument("--limit", type=positive(int, "--limit"), default=None, metavar="K",
                   help="only the first K matching targets, in catalog order")
    add_boundary_options(p)
    p.add_argument("--tof-min", type=hours("--tof-min"), default=None, metavar="H", help="shortest flight time, h (default 4.16)")
    p.add_argument("--tof-max", type=hours("--tof-max"), default=None, metavar="H", help="longest flight time, h (default 6.0)")
    p.add_argument("--count", type=positive(int, "--count"), default=6, metavar="B", help="flight times per target (default 6)")
    p.add_argument("--refine", action=argparse.BooleanOptionalAction, default=False,
                   help="refine every rollout with SCvx* and rank by the converged Δv (default: no)")
    p.add_argument("--model", default=None, help="elliptic checkpoint directory (default: the shipped models/elliptic)")
    p.add_argument("--precision", choices=["fp32", "bf16"], default="fp32",
                   help="ART arithmetic: fp32 (default) or bf16 autocast (faster on CPUs with AMX)")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=positive(int, "--workers"), default=None, help="local worker processes (default: all cores)")
    ex.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask distributed cluster instead")
    p.add_argument("--out", default="tradespace-sweep", help="directory for sweep.csv and sweep.png (default ./tradespace-sweep)")
    p.add_argument("--show", type=non_negative_int("--show"), default=10, help="rows of the ranking to print (default 10)")
    p.add_argument("--force", action="store_true", help="allow ranges outside the model's trained range (with a warning)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_fidelity_option(p, default=None, note="the default with --refine; without, c₁ counts the rollout's "
                                               "violations on the LTV model it was rolled out on")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("evaluate", help="RQ1/RQ2: CVX-SCP against ART-SCP on held-out test scenarios",
                       description=cmd_evaluate.__doc__)
    p.add_argument("--experiment", choices=["leo", "elliptic", "debris"], required=True,
                   help="leo / elliptic: the scenario's sampler; debris: catalog objects as elliptic chiefs")
    p.add_argument("--count", type=positive(int, "--count"), default=2000, help="test scenarios (default 2000)")
    p.add_argument("--seed", type=non_negative_int("--seed"), default=1000,
                   help="test-scenario seed; must differ from the model's training seed (default 1000)")
    p.add_argument("--model", default=None,
                   help="checkpoint directory (default: models/leo for leo, models/elliptic otherwise)")
    p.add_argument("--catalog", metavar="FILE", default=None, help="TLE/3LE or OMM catalog (debris only; required)")
    p.add_argument("--out", default=None, help="results directory (default ./tradespace-eval-<experiment>; "
                                               "rerun the same command to resume)")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=positive(int, "--workers"), default=None,
                    help="local worker processes (default: all cores)")
    ex.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask distributed cluster instead")
    p.add_argument("--monte-carlo", type=non_negative_int("--monte-carlo"), default=20, metavar="K",
                   help="Monte Carlo check of the chance constraint on K converged ART-SCP solutions (default 20)")
    p.add_argument("--nonlinear", type=non_negative_int("--nonlinear"), default=20, metavar="K",
                   help="fly K converged ART-SCP solutions through two-body + J2 (default 20)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of the tables")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_fidelity_option(p)
    p.set_defaults(func=cmd_evaluate,
                   resume_hint="finished chunks are saved in {out}; rerun the same command to resume")

    p = sub.add_parser("export", help="a saved trajectory as CCSDS OEM ephemerides and a maneuver plan",
                       description=cmd_export.__doc__)
    p.add_argument("file", help="a pareto.json written by `tradespace pareto`")
    p.add_argument("--tof", type=hours("--tof"), required=True, metavar="H", help="the flight time, h (as in the table)")
    p.add_argument("--method", choices=["art-scp", "cvx-scp", "art", "cvx"], default="art-scp",
                   help="which trajectory at that flight time (default art-scp)")
    p.add_argument("--epoch", metavar="ISO_UTC", default=None,
                   help="UTC epoch of the study's t = 0 (default: the study's, from its catalog element set)")
    p.add_argument("--step", type=positive(float, "--step"), default=60.0, metavar="S",
                   help="ephemeris step, s (default 60; the largest step not above it that divides the burn interval)")
    p.add_argument("--out", default="tradespace-export", help="directory for the files (default ./tradespace-export)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("verify", help="fly saved trajectories (pareto.json or solve --json) through two-body + J2",
                       description=cmd_verify.__doc__)
    p.add_argument("file", help="a pareto.json, or a trajectory JSON from `tradespace solve --json`")
    p.add_argument("--all", action="store_true", help="a study's ART rollouts and relaxations too (they make no "
                                                       "safety claim, so they do not count for the exit code)")
    p.add_argument("--json", action="store_true", help="print the flights as JSON instead of the table")
    p.set_defaults(func=cmd_verify)

    return parser


# ----- how a command ends ------------------------------------------------------------------------

class Stopped(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: the command stops, keeps what it finished, exits 128 + signal."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


STOP_GRACE_S = 5.0  # after the first signal, the process is gone within this, cleanup or not


def _on_signal(signum: int, frame) -> None:
    """The first SIGINT/SIGTERM raises :class:`Stopped` in the main thread; later ones are ignored,
    and a watchdog ends the process after STOP_GRACE_S whatever the cleanup is doing."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    # background threads (the executor's manager) fail as their workers are ended: expected, not news
    threading.excepthook = lambda args: None

    def watchdog():
        time.sleep(STOP_GRACE_S)
        os._exit(128 + signum)

    threading.Thread(target=watchdog, daemon=True).start()
    raise Stopped(signum)


def _end(code: int) -> "NoReturn":
    """Leave now: flush what was printed, end any worker processes, release multiprocessing's
    semaphores (its own exit hook), and skip the rest of the interpreter's shutdown: joining the
    executor threads there is where interrupted runs used to hang, and tearing down torch's threads
    mid-signal once ended in a fatal error."""
    import multiprocessing
    import multiprocessing.util

    from tradespace.parallel import end_processes

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    end_processes(multiprocessing.active_children())
    multiprocessing.util._exit_function()  # noqa: SLF001 - the atexit hook os._exit would skip
    os._exit(code)


def _stop_message(args: argparse.Namespace, signum: int) -> str:
    hint = getattr(args, "resume_hint", None)  # what an interrupted command has kept, and how to go on
    out = getattr(args, "out", None) or f"tradespace-eval-{getattr(args, 'experiment', '')}"
    what = "interrupted" if signum == signal.SIGINT else "terminated"
    return f"tradespace: {what}" + ("" if hint is None else "; " + hint.format(out=out))


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command. Exit codes: 0 done; 1 the command's own negative answer (verify: not safe)
    or a closed output pipe; 2 a user error, one line on stderr (bad input, an unusable file, an
    output that cannot be written: full disk, read-only, another process's directory); 130/143
    interrupted by SIGINT/SIGTERM, finished work kept."""
    in_main_thread = threading.current_thread() is threading.main_thread()
    if in_main_thread:
        previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    args = argparse.Namespace()  # a signal may arrive while the options are parsed
    try:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return 0
            code = int(args.func(args) or 0)
            sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's shutdown
            return code
        except TradespaceError as exc:
            print(f"tradespace: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
        except BrokenPipeError:  # the reader went away (`tradespace sweep | head`): stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 1
        except Stopped as exc:
            print(_stop_message(args, exc.signum), file=sys.stderr)
            if __name__ == "__main__" or argv is None:  # a process of its own: leave at once, nothing left behind
                _end(128 + exc.signum)
            return 128 + exc.signum
        except KeyboardInterrupt:  # raised by the code itself (tests), not by a signal
            print(_stop_message(args, signal.SIGINT), file=sys.stderr)
            return 130
    finally:
        if in_main_thread:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def entry() -> "NoReturn":
    """The ``tradespace`` command: :func:`main`, then leave at once (:func:`_end`). By the time main
    returns every file is written and closed and every pool ended; the interpreter's own shutdown
    would then spend ≈ 0.5 s here tearing down torch, numba and matplotlib, for nothing the user sees."""
    _end(main())


if __name__ == "__main__":  # pragma: no cover
    entry()
