"""``tradespace pareto``: the Δv–flight-time trade for one target (the main job)."""

from __future__ import annotations

import argparse
import json
import os
import stat
from pathlib import Path

from tradespace import jsonio
from tradespace.atomic import atomic_write_text, os_reason, output_directory
from tradespace.cli.args import (
    CliError,
    add_boundary_options,
    add_fidelity_option,
    add_flight_time_options,
    final_from_args,
    flight_times,
    parse_elements,
    start_from_args,
)
from tradespace.cli.common import load_model, print_json, shipped, warn
from tradespace.cli.export import step_seconds


def add_parser(sub) -> None:
    p = sub.add_parser(
        "pareto",
        help="Δv against flight time for one target (the main job)",
        description=run.__doc__,
    )
    tg = p.add_mutually_exclusive_group()
    tg.add_argument(
        "--target",
        metavar="A_KM,E,I_DEG,RAAN_DEG,ARGP_DEG,M_DEG",
        help="target mean elements: a in km, angles in degrees (default: the paper's representative "
        "target a = 9500 km, e = 0.195)",
    )
    tg.add_argument(
        "--catalog",
        metavar="FILE",
        help="TLE/3LE or OMM (CSV, XML) catalog to pick the target from",
    )
    p.add_argument(
        "--object", metavar="NAME_OR_NORAD_ID", help="the catalog object (name, or NORAD id)"
    )
    add_boundary_options(p)
    add_flight_time_options(
        p,
        shortest="shortest flight time, hours (default 4.16)",
        longest="longest flight time, hours (default 6.0; at most the model's context, 6.0 h)",
        count="number of flight times, spread evenly (default 6)",
    )
    p.add_argument(
        "--refine",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="refine every ART and CVX trajectory with SCvx* (default: yes)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="elliptic checkpoint directory (default: the shipped models/elliptic)",
    )
    p.add_argument(
        "--out",
        default="tradespace-pareto",
        help="directory for report.html, pareto.json and the figures (default ./tradespace-pareto)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="run even outside the model's trained range (with a warning)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the JSON result (trajectories included) instead of the table",
    )
    add_fidelity_option(p)
    p.add_argument(
        "--epoch",
        metavar="ISO_UTC",
        default=None,
        help="the epoch of the target's elements, UTC (e.g. 2022-01-22T13:23:06.236Z; default: the catalog "
        "element set's epoch, none for --target); the export's ephemerides count from it",
    )
    p.add_argument(
        "--export",
        action="store_true",
        help="also export the cheapest passively safe refined trajectory into OUT/export (CCSDS OEM and "
        "maneuvers.csv; see `tradespace export`)",
    )
    p.add_argument(
        "--export-step",
        type=step_seconds("--export-step"),
        default=60.0,
        metavar="S",
        help="ephemeris step for --export, s, 0.1 to 3600 (default 60)",
    )
    p.add_argument(
        "--osculating",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="fly every refined trajectory through two-body + J2 from osculating states, re-solve it once "
        "on the flown offsets where the flight shows the model's error (the osculating closure), and "
        "report its terminal miss and drift margins, m (default: yes; about 0.5 s each, plus a warm "
        "SCvx* per closure round)",
    )
    p.set_defaults(func=run)


def target_from_args(args: argparse.Namespace):
    """(name, mean elements, epoch ISO UTC or None, frame) of the target: --target, or --catalog with
    --object; (None, None, None, "GCRF") if neither."""
    if args.catalog is not None:
        from tradespace.mission.catalog import find_object, read_catalog

        if args.object is None:
            raise CliError("--catalog needs --object NAME_OR_NORAD_ID to pick the target")
        entry = find_object(read_catalog(args.catalog), args.object)
        return (
            f"{entry.name or 'object'} (NORAD {entry.norad_id}, epoch {entry.epoch})",
            entry.elements,
            entry.epoch,
            "TEME",
        )
    if args.object is not None:
        raise CliError("--object needs --catalog FILE")
    if args.target is None:
        return None, None, None, "GCRF"
    return f"target {args.target}", parse_elements(args.target, "--target"), None, "GCRF"


def run(args: argparse.Namespace) -> int:
    """The Δv–flight-time trade for one target: CVX, ART (one batched pass), and with refinement
    ART-SCP and CVX-SCP per flight time; a table, JSON, figures and an HTML report. With no
    arguments: the paper's representative scenario with the shipped elliptic model."""
    from tradespace import plotting
    from tradespace.mission import pareto, report

    if args.export:
        _export_directory(Path(args.out), create=False)  # a file there: refused before the study
    name, chief, epoch, frame = target_from_args(args)
    rep = pareto.representative()
    chief = rep.chief if chief is None else chief
    x0, xf_rtn = start_from_args(args, chief).x0(chief), final_from_args(args)
    if args.epoch is not None:
        from tradespace.mission.epochs import parse_epoch

        epoch = parse_epoch(args.epoch, "--epoch").isot + "Z"
    spec = pareto.TradeSpec(
        chief,
        x0,
        xf_rtn,
        *flight_times(args),
        args.count,
        name=name or rep.name,
        epoch_utc=epoch,
        frame=frame,
    )
    ckpt = load_model(args.model, "elliptic")
    warn(pareto.validate(spec, ckpt, args.force))
    with output_directory(
        args.out
    ) as out:  # checked writable before the study, ours alone while it runs
        result = pareto.run(
            spec,
            ckpt,
            refine=args.refine,
            model_name=str(args.model or shipped("elliptic")),
            force=args.force,
            fidelity=args.fidelity,
            osculating=args.osculating,
            side_tasks=(plotting.import_libraries,),
        )  # imported while the workers refine
        text = report.json_text(
            result
        )  # serialized before any file is written: no new figures beside an old report
        figs, plots = report.render(result, out)
        atomic_write_text(out / "pareto.json", text)
        html = report.write_html(result, figs, out / "report.html", plots)
        exported = _export_cheapest(result, out, args) if args.export else []
    if args.json:
        return print_json(result.to_dict())
    print(
        f"{spec.name}: a = {chief.a / 1e3:.1f} km, e = {float(chief.e):.4f}; {len(result.points)} flight times, "
        f"{'refined with SCvx*' if args.refine else 'no refinement'}"
    )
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
        raise CliError(
            "--export: no refined trajectory of the study is passively safe; nothing to export"
        )
    doc = json.loads(
        jsonio.dumps(result.to_dict())
    )  # pareto.json's document, not read back from disk
    where = str(out / "pareto.json")
    choice, epoch = export.prepare_in(doc, where, best[0].tof_h, best[1].replace("_", "-"))
    return export.export(choice, epoch, _export_directory(out, create=True), args.export_step)


def _export_directory(out: Path, create: bool) -> Path:
    """``OUT/export``: a directory, or nothing yet (made with ``create``); a file, a link or
    anything else there is refused in one line (never replaced, never written through)."""
    target = out / "export"
    if create:
        try:
            target.mkdir()
        except FileExistsError:
            pass
        except OSError as exc:
            raise CliError(f"--export: cannot create {target} ({os_reason(exc)})") from None
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise CliError(f"--export: {target}: {os_reason(exc)}") from None
    if not stat.S_ISDIR(st.st_mode):
        what = "a symbolic link" if stat.S_ISLNK(st.st_mode) else "a file"
        raise CliError(
            f"--export: {target} is {what}, not a directory; move it or choose another --out"
        )
    return target
