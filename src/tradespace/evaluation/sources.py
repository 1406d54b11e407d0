"""Where the evaluation's test scenarios come from: the experiments and the debris chiefs.

Experiments (``EXPERIMENTS``): ``leo`` and ``elliptic`` draw ``scenarios.sample(scenario, seed, i)``
with a seed other than the model's training seed; ``debris`` takes catalog objects as chiefs with
the elliptic scenario's boundary conditions (``scenarios.elliptic_problem``).

Debris sampling (the paper: "targets are chosen in proportion to the logarithmic density across
semimajor axis and eccentricity within each (a, e) grid cell"). Reading fixed here: objects with
6500 < a < 10000 km and 1e-3 < e < 0.3 are binned on ``DEBRIS_GRID`` (a linear, e logarithmic);
a cell holding n_c objects is drawn with probability ∝ log(1 + n_c), uniformly among its objects,
i.e. object weight log(1 + n_c)/n_c; ``DEBRIS_TARGETS`` objects are drawn without replacement. The
sampled cell density is then ~ the logarithm of the raw one. Scenario i takes object
``rng(seed, i).integers(500)`` as its chief and ``elliptic_problem(seed, i, chief)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tradespace import scenarios
from tradespace.orbits import OrbitalElements
from tradespace.scenarios import Problem

EXPERIMENTS: tuple[str, ...] = ("leo", "elliptic", "debris")
SCENARIO_OF = {"leo": "leo", "elliptic": "elliptic", "debris": "elliptic"}
DEFAULT_SEED = 1000
DEBRIS_A_RANGE_M = (6.5e6, 1.0e7)
DEBRIS_E_RANGE = (1e-3, 0.3)
DEBRIS_TARGETS = 500
DEBRIS_GRID = (14, 15)  # (a bins, linear, 250 km wide; e bins, logarithmic)
_DEBRIS_SALT = 31


@dataclass(frozen=True)
class DebrisTarget:
    """A catalog object used as chief: NORAD id, name, mean elements (SI)."""

    norad_id: int
    name: str
    elements: OrbitalElements

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: NORAD id, name, a km, e, angles in degrees."""
        oe = self.elements
        return {
            "norad_id": self.norad_id,
            "name": self.name,
            "a_km": float(oe.a) / 1e3,
            "e": float(oe.e),
            "i_deg": float(np.degrees(oe.i)),
            "raan_deg": float(np.degrees(oe.raan)),
            "argp_deg": float(np.degrees(oe.argp)),
            "M_deg": float(np.degrees(oe.M)),
        }


@dataclass(frozen=True)
class ScenarioSource:
    """How scenario ``index`` of an experiment is built (picklable; sent to every task)."""

    experiment: str
    seed: int
    targets: tuple[DebrisTarget, ...] = ()

    def target_index(self, index: int) -> int | None:
        """Debris: which of ``targets`` is the chief of scenario ``index`` (a function of (seed, index))."""
        if self.experiment != "debris":
            return None
        rng = np.random.default_rng(
            np.random.SeedSequence([int(self.seed), int(index), _DEBRIS_SALT])
        )
        return int(rng.integers(len(self.targets)))

    def problem(self, index: int) -> Problem:
        """The test problem of scenario ``index``."""
        if self.experiment == "debris":
            return scenarios.elliptic_problem(
                self.seed, index, chief=self.targets[self.target_index(index)].elements
            )
        return scenarios.sample(SCENARIO_OF[self.experiment], self.seed, index)


def debris_cells(a_m: np.ndarray, e: np.ndarray, grid: tuple[int, int] = DEBRIS_GRID) -> np.ndarray:
    """Flat (a, e) grid cell index ``(n,)`` of objects ``a_m`` (m) and ``e``, both ``(n,)``, on the
    debris range: a linear, e logarithmic (``grid`` = (a bins, e bins))."""
    a_edges = np.linspace(*DEBRIS_A_RANGE_M, grid[0] + 1)
    e_edges = np.geomspace(*DEBRIS_E_RANGE, grid[1] + 1)
    ia = np.clip(np.searchsorted(a_edges, a_m, side="right") - 1, 0, grid[0] - 1)
    ie = np.clip(np.searchsorted(e_edges, e, side="right") - 1, 0, grid[1] - 1)
    return ia * grid[1] + ie


def debris_weights(
    a_m: np.ndarray, e: np.ndarray, grid: tuple[int, int] = DEBRIS_GRID
) -> np.ndarray:
    """Sampling probability ``(n,)`` of each object: log(1 + n_c)/n_c for its cell's count n_c, normalized."""
    cells = debris_cells(a_m, e, grid)
    counts = np.bincount(cells, minlength=grid[0] * grid[1])[cells].astype(float)
    w = np.log1p(counts) / counts
    return w / w.sum()


def sample_debris(entries: list, seed: int, n: int = DEBRIS_TARGETS) -> tuple[DebrisTarget, ...]:
    """``n`` catalog entries (already filtered to the debris range) drawn without replacement with
    :func:`debris_weights`, from ``seed``; all of them if there are fewer."""
    a = np.array([float(x.elements.a) for x in entries])
    e = np.array([float(x.elements.e) for x in entries])
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _DEBRIS_SALT]))
    pick = np.sort(
        rng.choice(len(entries), size=min(n, len(entries)), replace=False, p=debris_weights(a, e))
    )
    return tuple(
        DebrisTarget(int(entries[j].norad_id), str(entries[j].name), entries[j].elements)
        for j in pick
    )


def normalized_entropy(cells: np.ndarray, n_cells: int) -> float:
    """Shannon entropy of the cell histogram divided by log(#occupied cells): 1 is perfectly flat."""
    counts = np.bincount(cells, minlength=n_cells)
    p = counts[counts > 0] / counts.sum()
    return float(-(p * np.log(p)).sum() / np.log(max(len(p), 2)))


def debris_source(
    catalog_path: Path, seed: int
) -> tuple[ScenarioSource, dict[str, Any], dict[str, np.ndarray]]:
    """Read ``catalog_path``, filter it to the debris range and sample the chiefs from ``seed``.

    Returns the debris source, its manifest/summary entries (catalog, sha256, counts, grid,
    entropies) and the filtered catalog's arrays ``(n,)``: a_km, e, i_deg (for the figures).
    Raises :class:`tradespace.mission.catalog.CatalogError` for an unusable catalog and for one
    with no object in the debris range.
    """
    from tradespace.atomic import file_sha256
    from tradespace.mission.catalog import CatalogError, filter_entries, read_catalog

    catalog = read_catalog(catalog_path)
    entries = filter_entries(catalog.entries, a_range_m=DEBRIS_A_RANGE_M, e_range=DEBRIS_E_RANGE)
    if not entries:
        raise CatalogError(
            f"{catalog_path}: no object with {DEBRIS_A_RANGE_M[0] / 1e3:g} < a < "
            f"{DEBRIS_A_RANGE_M[1] / 1e3:g} km and {DEBRIS_E_RANGE[0]:g} < e < {DEBRIS_E_RANGE[1]:g}"
        )
    targets_ = sample_debris(entries, seed)
    pool = {
        "a_km": np.array([float(x.elements.a) / 1e3 for x in entries]),
        "e": np.array([float(x.elements.e) for x in entries]),
        "i_deg": np.array([float(np.degrees(x.elements.i)) for x in entries]),
    }
    n_cells = DEBRIS_GRID[0] * DEBRIS_GRID[1]
    ta = np.array([float(t.elements.a) for t in targets_])
    te = np.array([float(t.elements.e) for t in targets_])
    info = {
        "catalog": str(catalog_path),
        "catalog_sha256": file_sha256(Path(catalog_path)),
        "read": len(catalog.entries),
        "skipped": len(catalog.errors),
        "filtered": len(entries),
        "targets": len(targets_),
        "grid": list(DEBRIS_GRID),
        "entropy_filtered": normalized_entropy(
            debris_cells(pool["a_km"] * 1e3, pool["e"]), n_cells
        ),
        "entropy_sampled": normalized_entropy(debris_cells(ta, te), n_cells),
    }
    return ScenarioSource("debris", seed, targets_), info, pool
