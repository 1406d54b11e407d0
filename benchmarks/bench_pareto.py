"""The default trade study end to end: where `tradespace pareto`'s wall time goes.

Run:  python benchmarks/bench_pareto.py [--runs 3] [-- EXTRA PARETO ARGS]

Each run is a fresh process (`python -m tradespace.cli pareto --out TMP ...`, so imports, the
model load and the worker start-up count, as they do for a user); the first run after a change of
the network also exports the decoding graph (`tradespace.model.compiled`), so a warm-up run comes
first and is not counted. Per run it prints the wall time, the study's own time and its phases from
pareto.json's ``timing_s`` (CVX and ART, the refinements on the workers, the osculating flights
and closure), and what is left outside the study (imports, the model load, figures, the report).
The issue's goal is < 10 s wall. Compare runs of one machine only, taken close together.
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
        subprocess.run([sys.executable, "-m", "tradespace.cli", "pareto", "--out", str(out), *extra], check=True,
                       stdout=subprocess.DEVNULL, env=env)
        wall = time.perf_counter() - t0
        doc = json.loads((out / "pareto.json").read_text())
    row = {"wall": wall, "study": doc["total_runtime_s"], **doc.get("timing_s", {})}
    row["outside the study"] = wall - row["study"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("extra", nargs="*", help="more `tradespace pareto` arguments (after --)")
    args = ap.parse_args()
    env = dict(os.environ)
    one_run(args.extra, env)  # warm-up: the decoding graph's export, the page cache
    rows = []
    for r in range(args.runs):
        rows.append(one_run(args.extra, env))
        print(f"run {r + 1}: " + ", ".join(f"{k} {v:.2f} s" for k, v in rows[-1].items()), flush=True)
    keys = list(rows[0])
    print(f"median of {args.runs}: " + ", ".join(f"{k} {np.median([row[k] for row in rows]):.2f} s" for k in keys))


if __name__ == "__main__":
    main()
