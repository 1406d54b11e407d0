"""Checkpoints: ``model.safetensors`` (weights) + ``config.json`` (model config, normalization,
scenario, dataset manifest hash, training record). Both written atomically.

Loading validates everything and raises :class:`CheckpointError` with one line naming the problem:
a missing file, unreadable JSON, an unknown format version, weights that do not match the config.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from tradespace.atomic import atomic_write
from tradespace.model.network import ART, ARTConfig
from tradespace.model.tokens import Normalization

FORMAT = "tradespace-art-checkpoint"
VERSION = 1
WEIGHTS = "model.safetensors"
CONFIG = "config.json"


class CheckpointError(Exception):
    """A checkpoint that cannot be used."""


@dataclass
class Checkpoint:
    model: ART
    config: ARTConfig
    norm: Normalization
    scenario: str
    meta: dict[str, Any]


def save(directory: Path | str, model: ART, norm: Normalization, scenario: str, meta: dict[str, Any]) -> None:
    from safetensors.torch import save_file

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    atomic_write(directory / WEIGHTS, lambda p: save_file(state, p))
    doc = {"format": FORMAT, "version": VERSION, "scenario": scenario, "model": model.cfg.to_dict(),
           "normalization": norm.to_dict(), **meta}
    text = json.dumps(doc, indent=1) + "\n"
    atomic_write(directory / CONFIG, lambda p: Path(p).write_text(text))


def load(directory: Path | str, device: str = "cpu") -> Checkpoint:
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
        scenario = str(doc["scenario"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{directory / CONFIG}: malformed ({exc})") from None
    try:
        state = load_file(str(directory / WEIGHTS), device=device)
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{directory / WEIGHTS}: unreadable weights ({exc})") from None
    model = ART(cfg)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        raise CheckpointError(f"{directory / WEIGHTS}: weights do not match config.json "
                              f"({first[1].strip() if len(first) > 1 else first[0]})") from None
    model.to(device).eval()
    meta = {k: v for k, v in doc.items() if k not in ("format", "version", "scenario", "model", "normalization")}
    return Checkpoint(model, cfg, norm, scenario, meta)
