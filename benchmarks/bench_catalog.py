"""Reading a catalog: the time `pareto --catalog`, `sweep` and the debris experiment pay before any work.

Run:  python benchmarks/bench_catalog.py [FILE] [--repeat 3]

Prints the best of ``repeat`` reads of FILE (default: the shared 2022 snapshot) with its entry and
skipped-record counts, and the cost of one validated element set of plain numbers (what the reader
builds per record). Public API only, so ``PYTHONPATH=<other checkout>/src python
benchmarks/bench_catalog.py`` times another version of the code (run the two in turn).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tradespace.mission.catalog import read_catalog
from tradespace.orbits import OrbitalElements

SHARED = (
    Path(__file__).resolve().parents[1].parent / "shared" / "data" / "catalog" / "odap_3le_2022.txt"
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", default=str(SHARED))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if not Path(args.file).is_file():
        raise SystemExit(
            f"bench_catalog: no catalog at {args.file} (give one as the first argument)"
        )
    best, catalog = float("inf"), None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        catalog = read_catalog(args.file)
        best = min(best, time.perf_counter() - t0)
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        OrbitalElements(7.0e6, 0.01, 1.0, -1.0, 7.0, 100.0)
    per_set = (time.perf_counter() - t0) / n
    print(
        f"{args.file}: {len(catalog.entries)} entries, {len(catalog.errors)} skipped records; "
        f"read in {best:.2f} s (best of {args.repeat}); one element set of plain numbers {per_set * 1e6:.1f} µs"
    )


if __name__ == "__main__":
    main()
