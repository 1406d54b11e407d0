"""Compare two output trees of tradespace (pareto.json, sweep.csv, evaluation chunks/checks/results,
solve JSON) with the timing fields ignored: the check that a refactor left behaviour unchanged.

Run:  python benchmarks/compare_outputs.py OLD_DIR NEW_DIR [REL_TOL]
      (REL_TOL > 0 also allows an absolute 1e-9 on each number; default 0: identical)
Exit code 1 if any file differs or is missing.
"""

import csv
import json
import math
import sys
from pathlib import Path

SKIP = {
    "runtime_s",
    "total_runtime_s",
    "art_batch_runtime_s",
    "elapsed_s",
    "runtime_split",
    "runtime",
    "worker_seconds_per_scenario",
    "timing_s",
    "model",
    "model_path",
    "out",
}


def strip(o, path=""):
    if isinstance(o, dict):
        return {k: strip(v, path + "/" + k) for k, v in o.items() if k not in SKIP}
    if isinstance(o, list):
        return [strip(v, path) for v in o]
    return o


def diff(a, b, path="", out=None, tol=0.0):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in set(a) | set(b):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'new' if k in b else 'old'}")
            else:
                diff(a[k], b[k], f"{path}/{k}", out, tol)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} vs {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", out, tol)
    elif isinstance(a, float) and isinstance(b, float):
        if not (
            a == b
            or (math.isnan(a) and math.isnan(b))
            or abs(a - b) <= tol * max(abs(a), abs(b)) + (1e-9 if tol else 0.0)
        ):
            out.append(f"{path}: {a!r} vs {b!r}")
    elif a != b:
        out.append(f"{path}: {a!r} vs {b!r}")
    return out


def load(p):
    if p.suffix == ".json":
        return strip(json.loads(p.read_text()))
    if p.suffix == ".csv":
        return list(csv.reader(p.open()))
    return p.read_text()


old, new = Path(sys.argv[1]), Path(sys.argv[2])
TOL = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
bad = 0
for f in sorted(old.rglob("*")):
    if f.suffix not in (".json", ".csv") or not f.is_file():
        continue
    g = new / f.relative_to(old)
    if not g.exists():
        print(f"MISSING {g}")
        bad += 1
        continue
    d = diff(load(f), load(g), out=[], tol=TOL)
    if d:
        bad += 1
        print(f"DIFF {f.relative_to(old)}: {len(d)} differences, e.g. {d[:4]}")
    else:
        print(f"same {f.relative_to(old)}")
sys.exit(1 if bad else 0)
