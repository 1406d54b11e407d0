"""Checkpoints: ``model.safetensors`` (weights) + ``config.json`` (model config, normalization,
scenario, dataset manifest hash, training record). Both written atomically.

Loading validates everything and raises :class:`CheckpointError` with one line naming the problem:
a missing file, unreadable JSON, an unknown format version, a malformed model config or
normalization (types, ranges, shapes), weights whose SHA-256 differs from the one config.json
records (``weights_sha256``: corrupt or replaced), weights that do not match the config.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tradespace import scenarios
from tradespace.atomic import atomic_write_bytes, atomic_write_text, file_sha256
from tradespace.errors import InputError, TradespaceError
from tradespace.model.config import ARTConfig
from tradespace.model.tokens import Normalization, observation_width

if TYPE_CHECKING:
    from tradespace.model.network import ART

FORMAT = "tradespace-art-checkpoint"
VERSION = 1
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
CHECKSUM = "weights_sha256"  # config.json's key for the SHA-256 (hex) of the weights file
_RESERVED = (
    "format",
    "version",
    "scenario",
    CHECKSUM,
    "model",
    "normalization",
)  # not training metadata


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
    def of(cls, scenario: str) -> TrainedRange:
        """The range of ``scenario``'s table (LEO: its one chief; elliptic: the chief grid)."""
        table = scenarios.spec(scenario)
        if scenario == "leo":
            a, e = (float(scenarios.LEO_CHIEF.a),) * 2, (float(scenarios.LEO_CHIEF.e),) * 2
        else:
            g = scenarios.ELLIPTIC_CHIEF_GRID
            a, e = (float(g.a.min()), float(g.a.max())), (float(g.e.min()), float(g.e.max()))
        lo, hi = table.tof_range_s
        return cls((a[0] / 1e3, a[1] / 1e3), e, (lo / 3600, hi / 3600))

    def issues(
        self,
        a_km: float | tuple[float, float],
        e: float | tuple[float, float],
        tof_h: tuple[float, float],
        tol: float = 0.01,
    ) -> list[str]:
        """How a request leaves the range (empty if inside): the target's a (km) and e, each a value
        or an interval (a catalog sweep), and the shortest and longest flight time (h); ``tol`` is
        the relative slack on each bound. The one statement of this policy (pareto and sweep)."""
        out = []

        def check(what: str, req, bounds: tuple[float, float], fmt: str) -> None:
            lo, hi = (req, req) if np.isscalar(req) else req
            if lo < bounds[0] * (1 - tol) or hi > bounds[1] * (1 + tol):
                shown = f"{lo:{fmt}}" if lo == hi else f"{lo:{fmt}} .. {hi:{fmt}}"
                out.append(
                    f"{what} {shown} is outside the trained range {bounds[0]:{fmt}} .. {bounds[1]:{fmt}}"
                )

        check("target a [km]", a_km, self.a_km, ".0f")
        check("target e", e, self.e, ".3g")
        check("shortest flight time [h]", tof_h[0], self.tof_h, ".2f")
        check("longest flight time [h]", tof_h[1], self.tof_h, ".2f")
        return out

    def admit(
        self,
        a_km: float | tuple[float, float],
        e: float | tuple[float, float],
        tof_h: tuple[float, float],
        force: bool = False,
    ) -> list[str]:
        """The policy for a request outside the range: refused (InputError naming the range)
        unless ``force``, and then its issues are returned as warnings to show and to report."""
        found = self.issues(a_km, e, tof_h)
        if found and not force:
            raise InputError(
                "; ".join(found) + " (the model was not trained there; --force runs it anyway, "
                "with a warning)"
            )
        return found


@dataclass
class Checkpoint:
    """A loaded model: the network, its config and normalization, the scenario it was trained on
    and the training record (``meta``: dataset, steps, losses).

    The torch network (:attr:`net`) is built from the weights on first use: a rollout run by ONNX
    Runtime from the cached graph (:mod:`tradespace.model.compiled`) never needs it, and importing
    torch costs seconds (docs/decisions/0008-onnx-decoding-step.md)."""

    _net: ART | None  # the network, or None until :attr:`net` builds it from ``_weights``
    config: ARTConfig
    norm: Normalization
    scenario: str
    meta: dict[str, Any]
    directory: Path | None = None  # where it was loaded from (None: built in memory)
    weights_sha256: str = (
        ""  # of model.safetensors, as config.json records it ("" when built in memory)
    )
    runtime: dict = field(
        default_factory=dict, repr=False
    )  # built on use: ONNX Runtime sessions (model.compiled)
    _weights: dict | None = field(
        default=None, repr=False
    )  # name → numpy array, read and checked by load
    _device: str = "cpu"

    @property
    def net(self) -> ART:
        """The torch network (built here on first use; CheckpointError if the weights do not fit
        the config)."""
        if self._net is None:
            self._net = _build(self._weights, self.config, self._device, self.directory)
            self._weights = None
        return self._net

    @property
    def trained_range(self) -> TrainedRange:
        return TrainedRange.of(self.scenario)

    @property
    def training_seeds(self) -> tuple[int, ...]:
        """The seeds of every dataset behind the weights, sorted: its own and, for a fine-tune, those
        of the checkpoints it started from (``training_seeds`` in config.json; a checkpoint written
        before that field: its data's and its ``init``'s data's). Empty if none is recorded."""
        seeds = {int(v) for v in self.meta.get("training_seeds", ())}
        for data in (self.meta.get("data"), (self.meta.get("init") or {}).get("data")):
            if isinstance(data, dict) and data.get("seed") is not None:
                seeds.add(int(data["seed"]))
        return tuple(sorted(seeds))


def shipped(scenario: str) -> Path:
    """The shipped model of a scenario: ``$TRADESPACE_MODELS/<scenario>``, else the repository's ``models/``."""
    root = os.environ.get("TRADESPACE_MODELS")
    base = Path(root) if root else Path(__file__).resolve().parents[3] / "models"
    return base / scenario


def save(
    directory: Path | str, net: ART, norm: Normalization, scenario: str, meta: dict[str, Any]
) -> None:
    """Write the weights, then config.json with their SHA-256 (each atomically). Interrupted in
    between, the directory holds new weights under an old checksum: :func:`load` refuses it."""
    from safetensors.torch import save as serialize

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    weights = serialize(state)  # in memory: a full disk is then one clean OSError on the write
    atomic_write_bytes(directory / WEIGHTS, weights)
    digest = hashlib.sha256(weights).hexdigest()  # of the bytes written, not of the tensors
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "scenario": scenario,
        CHECKSUM: digest,
        "model": net.cfg.to_dict(),
        "normalization": norm.to_dict(),
        **{k: v for k, v in meta.items() if k not in _RESERVED},
    }
    text = json.dumps(doc, indent=1) + "\n"
    atomic_write_text(directory / CONFIG, text)


def load(directory: Path | str, device: str = "cpu", scenario: str | None = None) -> Checkpoint:
    """The checkpoint in ``directory``; with ``scenario``, refuse one trained for another scenario.
    The config, the weights' checksum and their values (finite) are checked here; that the weights
    fit the config is checked when the torch network is built (:attr:`Checkpoint.net`), and an
    exported graph is keyed by the config, so a stale one is never run with another."""
    directory = Path(directory)
    doc = _read_config(directory)
    expected, cfg, norm, trained_for = _parse_config(directory, doc)
    state = _read_weights(directory, expected)
    if scenario is not None and trained_for != scenario:
        raise CheckpointError(f"{directory}: a model of the {trained_for} scenario, not {scenario}")
    meta = {k: v for k, v in doc.items() if k not in _RESERVED}
    return Checkpoint(
        None, cfg, norm, trained_for, meta, directory, expected, _weights=state, _device=device
    )


def _read_config(directory: Path) -> dict:
    """config.json of a checkpoint directory, read and checked for its format, its version and a
    weights checksum (CheckpointError otherwise)."""
    if not directory.is_dir():
        raise CheckpointError(f"{directory}: no such checkpoint directory")
    for name in (CONFIG, WEIGHTS):
        if not (directory / name).is_file():
            raise CheckpointError(f"{directory}: missing {name} (not a tradespace checkpoint)")
    try:
        doc = json.loads((directory / CONFIG).read_text())
    except (OSError, ValueError, RecursionError) as exc:  # ValueError: bad JSON or not UTF-8
        raise CheckpointError(f"{directory / CONFIG}: unreadable ({_one_line(exc)})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CheckpointError(f"{directory / CONFIG}: not a tradespace ART checkpoint")
    if doc.get("version") != VERSION:
        raise CheckpointError(
            f"{directory / CONFIG}: checkpoint version {doc.get('version')} is not supported "
            f"(this tradespace reads version {VERSION})"
        )
    if CHECKSUM not in doc:
        raise CheckpointError(
            f"{directory / CONFIG}: no {CHECKSUM} (the checkpoint predates weight checksums and "
            f"its weights cannot be verified); retrain it or use a shipped model"
        )
    return doc


def _parse_config(directory: Path, doc: dict) -> tuple[str, ARTConfig, Normalization, str]:
    """config.json's weights checksum, model config, normalization and scenario, each validated
    and checked against the others (a one-line CheckpointError naming the field otherwise)."""
    try:
        expected = doc[CHECKSUM]
        if not (
            isinstance(expected, str)
            and len(expected) == 64
            and set(expected) <= set("0123456789abcdef")
        ):
            raise ValueError(f"{CHECKSUM} = {expected!r:.80}: must be 64 lowercase hex digits")
        cfg = ARTConfig.from_dict(doc["model"])
        norm = Normalization.from_dict(doc["normalization"])
        trained_for = doc["scenario"]
        if trained_for not in scenarios.SCENARIOS:
            raise ValueError(
                f"scenario = {trained_for!r:.80}: must be one of {', '.join(scenarios.SCENARIOS)}"
            )
        obs_dim = observation_width(trained_for, cfg.zem)
        if cfg.obs_dim != obs_dim:
            raise ValueError(
                f"model.obs_dim = {cfg.obs_dim}: must be {obs_dim} for the {trained_for} scenario"
                + (" with the zero-effort miss" if cfg.zem else "")
            )
        if norm.context != cfg.context:  # training fits the time-to-go scale to the model's context
            raise ValueError(
                f"normalization.context = {norm.context}: must equal model.context = {cfg.context}"
            )
    except KeyError as exc:
        raise CheckpointError(f"{directory / CONFIG}: malformed (missing {exc})") from None
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{directory / CONFIG}: malformed ({_one_line(exc)})") from None
    return expected, cfg, norm, trained_for


def _read_weights(directory: Path, expected: str) -> dict:
    """The weights file, name → numpy array, once its SHA-256 matches ``expected`` and every
    floating-point tensor is finite (CheckpointError otherwise)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    try:
        actual = file_sha256(directory / WEIGHTS)
    except OSError as exc:
        raise CheckpointError(
            f"{directory / WEIGHTS}: unreadable weights ({_one_line(exc)})"
        ) from None
    if actual != expected:
        raise CheckpointError(
            f"{directory / WEIGHTS}: checksum does not match {CONFIG} (corrupt or replaced "
            f"weights); restore the file or retrain"
        )
    try:
        state = load_file(str(directory / WEIGHTS))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(
            f"{directory / WEIGHTS}: unreadable weights ({_one_line(exc)})"
        ) from None
    bad = next(
        (
            k
            for k, v in state.items()
            if np.issubdtype(v.dtype, np.floating) and not np.isfinite(v).all()
        ),
        None,
    )
    if bad is not None:
        raise CheckpointError(
            f"{directory / WEIGHTS}: tensor {bad} holds NaN or infinite values (a diverged "
            f"training run?); retrain"
        )
    return state


def _build(weights: dict, cfg: ARTConfig, device: str, directory: Path | None) -> ART:
    """The torch network of ``cfg`` holding ``weights`` (name → numpy array), in eval mode on ``device``."""
    import torch

    from tradespace.model.network import ART

    with torch.device("meta"):  # no storage and no random initialization: the weights replace it
        net = ART(cfg)
    try:
        net.load_state_dict(
            {k: torch.from_numpy(np.array(v)) for k, v in weights.items()}, strict=True, assign=True
        )
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        raise CheckpointError(
            f"{directory / WEIGHTS}: weights do not match config.json "
            f"({first[1].strip() if len(first) > 1 else first[0]})"
        ) from None
    return net.to(device).eval()


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (a CheckpointError is printed as one)."""
    return " ".join(str(exc).split())
