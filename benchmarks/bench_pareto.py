"""The default trade study end to end: where `tradespace pareto`'s wall time goes.

Run:  python benchmarks/bench_pareto.py [--runs 3] [--against OTHER/src] [-- EXTRA PARETO ARGS]

Each run is a fresh process (`python -m tradespace.cli pareto --out TMP ...`, so imports, the
model load and the worker start-up count, as they do for a user); the first run after a change of
the network also exports the decoding graph (`tradespace.model.compiled`), so a warm-up run comes
first and is not counted. Per run it prints the wall time, the study's own time and its phases from
pareto.json's ``timing_s`` (CVX and ART, the refinements on the workers, the osculating flights
and closure), and what is left outside the study (imports, the model load, figures, the report).
The issue's goal is < 10 s wall. Compare runs of one machine only, taken close together.

``--against DIR``: a side-by-side comparison with another checkout's package (DIR: its ``src``,
put first on PYTHONPATH): the two run in turn, this one then the other, ``runs`` pairs after one
warm-up each, and the wall-time ratio is printed pair by pair (this machine's speed drifts by up
to 1.5× within minutes, so only paired ratios compare).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def one_run(extra: list[str], env: dict[str, str]) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "study"
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "tradespace.cli", "pareto", "--out", str(out), *extra],
            check=True,
            stdout=subprocess.DEVNULL,
            env=env,
        )
        wall = time.perf_counter() - t0
        doc = json.loads((out / "pareto.json").read_text())
    row = {"wall": wall, "study": doc["total_runtime_s"], **doc.get("timing_s", {})}
    row["outside the study"] = wall - row["study"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("extra", nargs="*", help="more `tradespace pareto` arguments (after --)")
    ap.add_argument(
        "--against", help="another checkout's src directory, run in turn with this one (paired)"
    )
    args = ap.parse_args()
    env = dict(os.environ)
    sides = {"this": env}
    if args.against:
        other = Path(args.against).resolve()
        if not (other / "tradespace" / "__init__.py").is_file():
            sys.exit(
                f"--against: {other} holds no tradespace package (give a checkout's src directory)"
            )
        sides["other"] = {
            **env,
            "PYTHONPATH": os.pathsep.join(filter(None, [str(other), env.get("PYTHONPATH")])),
        }
    for side_env in sides.values():
        one_run(args.extra, side_env)  # warm-up: the decoding graph's export, the page cache
    rows: dict[str, list[dict[str, float]]] = {name: [] for name in sides}
    for r in range(args.runs):
        for name, side_env in sides.items():
            rows[name].append(one_run(args.extra, side_env))
            print(
                f"run {r + 1} ({name}): "
                + ", ".join(f"{k} {v:.2f} s" for k, v in rows[name][-1].items()),
                flush=True,
            )
    for name, mine in rows.items():
        print(
            f"median of {args.runs} ({name}): "
            + ", ".join(f"{k} {np.median([row[k] for row in mine]):.2f} s" for k in mine[0])
        )
    if args.against:
        ratios = [a["wall"] / b["wall"] for a, b in zip(rows["this"], rows["other"])]
        print(
            "wall this/other per pair: "
            + ", ".join(f"{x:.2f}" for x in ratios)
            + f"; median {np.median(ratios):.2f}"
        )


if __name__ == "__main__":
    main()
