"""Checkpoints: ``model.safetensors`` (weights) + ``config.json`` (model config, normalization,
scenario, dataset manifest hash, training record). Both written atomically.

Loading validates everything and raises :class:`CheckpointError` with one line naming the problem:
a missing file, unreadable JSON, an unknown format version, weights that do not match the config.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tradespace import scenarios
from tradespace.atomic import atomic_write
from tradespace.errors import InputError, TradespaceError
from tradespace.model.network import ART, ARTConfig
from tradespace.model.tokens import Normalization

FORMAT = "tradespace-art-checkpoint"
VERSION = 1
WEIGHTS = "model.safetensors"
CONFIG = "config.json"


class CheckpointError(TradespaceError):
    """A checkpoint that cannot be used."""


@dataclass(frozen=True)
class TrainedRange:
    """What a model saw in training (its scenario's randomization table): chief a (km) and e
    intervals and the flight-time interval (h). Requests outside it are extrapolation."""

    a_km: tuple[float, float]
    e: tuple[float, float]
    tof_h: tuple[float, float]

    @classmethod
    def of(cls, scenario: str) -> "TrainedRange":
        """The range of ``scenario``'s table (LEO: its one chief; elliptic: the chief grid)."""
        table = scenarios.spec(scenario)
        if scenario == "leo":
            a, e = (float(scenarios.LEO_CHIEF.a),) * 2, (float(scenarios.LEO_CHIEF.e),) * 2
        else:
            g = scenarios.ELLIPTIC_CHIEF_GRID
            a, e = (float(g.a.min()), float(g.a.max())), (float(g.e.min()), float(g.e.max()))
        lo, hi = table.tof_range_s
        return cls((a[0] / 1e3, a[1] / 1e3), e, (lo / 3600, hi / 3600))

    def issues(self, a_km: float | tuple[float, float], e: float | tuple[float, float],
               tof_h: tuple[float, float], tol: float = 0.01) -> list[str]:
        """How a request leaves the range (empty if inside): the target's a (km) and e, each a value
        or an interval (a catalog sweep), and the shortest and longest flight time (h); ``tol`` is
        the relative slack on each bound. The one statement of this policy (pareto and sweep)."""
        out = []

        def check(what: str, req, bounds: tuple[float, float], fmt: str) -> None:
            lo, hi = (req, req) if np.isscalar(req) else req
            if lo < bounds[0] * (1 - tol) or hi > bounds[1] * (1 + tol):
                shown = f"{lo:{fmt}}" if lo == hi else f"{lo:{fmt}} .. {hi:{fmt}}"
                out.append(f"{what} {shown} is outside the trained range {bounds[0]:{fmt}} .. {bounds[1]:{fmt}}")

        check("target a [km]", a_km, self.a_km, ".0f")
        check("target e", e, self.e, ".3g")
        check("shortest flight time [h]", tof_h[0], self.tof_h, ".2f")
        check("longest flight time [h]", tof_h[1], self.tof_h, ".2f")
        return out

    def admit(self, a_km: float | tuple[float, float], e: float | tuple[float, float], tof_h: tuple[float, float],
              force: bool = False) -> list[str]:
        """The policy for a request outside the range: refused (InputError naming the range)
        unless ``force``, and then its issues are returned as warnings to show and to report."""
        found = self.issues(a_km, e, tof_h)
        if found and not force:
            raise InputError("; ".join(found) + " (the model was not trained there; --force runs it anyway, "
                             "with a warning)")
        return found


@dataclass
class Checkpoint:
    """A loaded model: the network, its config and normalization, the scenario it was trained on
    and the training record (``meta``: dataset, steps, losses)."""

    net: ART
    config: ARTConfig
    norm: Normalization
    scenario: str
    meta: dict[str, Any]

    @property
    def trained_range(self) -> TrainedRange:
        return TrainedRange.of(self.scenario)

    @property
    def training_seed(self) -> int | None:
        """The seed of the dataset it was trained on (None for checkpoints that do not record it)."""
        seed = self.meta.get("data", {}).get("seed")
        return None if seed is None else int(seed)


def shipped(scenario: str) -> Path:
    """The shipped model of a scenario: ``$TRADESPACE_MODELS/<scenario>``, else the repository's ``models/``."""
    root = os.environ.get("TRADESPACE_MODELS")
    base = Path(root) if root else Path(__file__).resolve().parents[3] / "models"
    return base / scenario


def save(directory: Path | str, net: ART, norm: Normalization, scenario: str, meta: dict[str, Any]) -> None:
    from safetensors.torch import save_file

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    atomic_write(directory / WEIGHTS, lambda p: save_file(state, p))
    doc = {"format": FORMAT, "version": VERSION, "scenario": scenario, "model": net.cfg.to_dict(),
           "normalization": norm.to_dict(), **meta}
    text = json.dumps(doc, indent=1) + "\n"
    atomic_write(directory / CONFIG, lambda p: Path(p).write_text(text))


def load(directory: Path | str, device: str = "cpu", scenario: str | None = None) -> Checkpoint:
    """The checkpoint in ``directory``; with ``scenario``, refuse one trained for another scenario."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    directory = Path(directory)
    if not directory.is_dir():
        raise CheckpointError(f"{directory}: no such checkpoint directory")
    for name in (CONFIG, WEIGHTS):
        if not (directory / name).is_file():
            raise CheckpointError(f"{directory}: missing {name} (not a tradespace checkpoint)")
    try:
        doc = json.loads((directory / CONFIG).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{directory / CONFIG}: unreadable ({exc})") from None
    if doc.get("format") != FORMAT:
        raise CheckpointError(f"{directory / CONFIG}: not a tradespace ART checkpoint")
    if doc.get("version") != VERSION:
        raise CheckpointError(f"{directory / CONFIG}: checkpoint version {doc.get('version')} is not supported "
                              f"(this tradespace reads version {VERSION})")
    try:
        cfg = ARTConfig.from_dict(doc["model"])
        norm = Normalization.from_dict(doc["normalization"])
        trained_for = str(doc["scenario"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{directory / CONFIG}: malformed ({exc})") from None
    try:
        state = load_file(str(directory / WEIGHTS), device=device)
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{directory / WEIGHTS}: unreadable weights ({exc})") from None
    net = ART(cfg)
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        raise CheckpointError(f"{directory / WEIGHTS}: weights do not match config.json "
                              f"({first[1].strip() if len(first) > 1 else first[0]})") from None
    net.to(device).eval()
    if scenario is not None and trained_for != scenario:
        raise CheckpointError(f"{directory}: a model of the {trained_for} scenario, not {scenario}")
    meta = {k: v for k, v in doc.items() if k not in ("format", "version", "scenario", "model", "normalization")}
    return Checkpoint(net, cfg, norm, trained_for, meta)
