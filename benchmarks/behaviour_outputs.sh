#!/usr/bin/env bash
# The outputs a refactor must leave unchanged, from the checkout whose src/ is SRC, into OUT:
# the default pareto, a two-point pareto with export, two sweeps, two small evaluations, three
# solves and a small dataset. Compare two such trees with benchmarks/compare_outputs.py.
#
# Run:  bash benchmarks/behaviour_outputs.sh SRC OUT [CATALOG]   (a venv with tradespace active;
#       CATALOG defaults to ../shared/data/catalog/odap_3le_2022.txt)
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: bash benchmarks/behaviour_outputs.sh SRC OUT [CATALOG]" >&2
  exit 2
fi
SRC=$(cd "$1" && pwd); OUT=$2
CAT=${3:-$(cd "$(dirname "$0")/.." && pwd)/../shared/data/catalog/odap_3le_2022.txt}
rm -rf "$OUT"; mkdir -p "$OUT"; OUT=$(cd "$OUT" && pwd); cd "$OUT"
export PYTHONPATH=$SRC
t() { tradespace "$@"; }
t pareto --out pareto > pareto.txt
t pareto --count 2 --export --epoch 2026-01-01T00:00:00Z --out pareto_export > pareto_export.txt
t sweep --catalog "$CAT" --limit 30 --out sweep --quiet > sweep.txt
t sweep --catalog "$CAT" --limit 4 --refine --out sweep_refine --quiet > sweep_refine.txt
t evaluate --experiment elliptic --count 6 --seed 9191 --monte-carlo 1 --nonlinear 1 \
  --out eval_elliptic --workers 2 --quiet > eval_elliptic.txt
t evaluate --experiment leo --count 6 --seed 9191 --out eval_leo --workers 2 --quiet > eval_leo.txt
t solve --scenario elliptic --seed 3 --index 2 --method art-scp --json > solve_artscp.json
t solve --scenario leo --seed 3 --index 2 --method scp --json > solve_scp.json
t solve --scenario leo --seed 3 --index 2 --method art --json > solve_art.json
t dataset generate --scenario leo --count 4 --out ds --seed 5 --workers 1 > ds.txt
echo "outputs in $OUT"
