"""The decoding step, run eagerly by torch or exported once and run by ONNX Runtime.

Why: a rollout is N calls of :meth:`tradespace.model.network.ART.step`, and in eager torch each
call is about a hundred small kernels, each paying the framework's dispatch; ONNX Runtime's
per-node overhead is far smaller (docs/decisions/0008-onnx-decoding-step.md). The step is a pure
function of arrays (the key/value cache an input, the new keys and values outputs), so the *same*
function is exported to an ONNX graph (torch's TorchScript-based exporter). There is no second
implementation of the network: the graph is a trace of ``ART.step``, and tests hold its output to
the eager step's within float32 rounding.

Two graphs per checkpoint: ``first`` (k = 0: no previous control, nothing cached) and ``next``.
Both have a dynamic batch size and cache length. They are cached on disk next to the checkpoint
(``<checkpoint>/.compiled/``, or the user cache directory where that is not writable), under a key
made of the weights' SHA-256, the torch and onnx versions and this package's network source, so a
retrained model, another library version or an edited network is exported again and a stale graph
is never used (writing a checkpoint's own directory removes its older graphs). Each entry's
manifest (``decode-<key>.json``, written after its graphs) records the key and each graph's file
name and SHA-256; a graph is used only if its bytes hash to the recorded value for this key and
variant and ONNX Runtime reads from it the inputs and outputs of that variant. Any other entry
(edited, truncated, swapped, another model's, without a manifest) is logged in one line and
exported again. Export or load failures fall back to the eager step with one logged line.

``Decoder.step`` is the interface the rollout uses: normalized float32 arrays in, u_k out, the cache
appended.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tradespace.atomic import atomic_write_bytes
from tradespace.errors import InputError, TradespaceError
from tradespace.model.cache import KVCache
from tradespace.model.config import ARTConfig

if TYPE_CHECKING:
    from tradespace.model.network import ART

log = logging.getLogger(__name__)

BACKENDS = ("auto", "onnx", "eager")
_VARIANTS = ("first", "next")
_CACHE_DIR = ".compiled"


class Decoder:
    """One decoding step on a cache: eager torch (:class:`EagerDecoder`) or ONNX Runtime
    (:class:`OnnxDecoder`); ``name`` says which."""

    name = "eager"

    def __init__(self, cfg: ARTConfig):
        self.cfg = cfg

    def new_cache(self, batch: int, limit: int) -> KVCache:
        """An empty cache for ``batch`` sequences of at most ``limit`` tokens, laid out for this decoder."""
        raise NotImplementedError

    def step(
        self,
        cache: KVCache,
        k: int,
        goal: np.ndarray,
        state: np.ndarray,
        rtg: np.ndarray,
        ctg: np.ndarray,
        obs: np.ndarray | None,
        prev_control: np.ndarray | None,
    ) -> np.ndarray:
        """Step k: inputs normalized float32 (B, ·) (``prev_control`` None at k = 0); returns the
        normalized u_k (B, 3) float32 and appends the step's tokens to ``cache``."""
        raise NotImplementedError


class EagerDecoder(Decoder):
    """:meth:`ART.decode` in torch on ``device``; ``precision`` "bf16" runs it under autocast."""

    def __init__(self, net: ART, device: str = "cpu", precision: str = "fp32"):
        import torch

        super().__init__(net.cfg)
        self.net = net.eval()  # inference: no dropout
        self.device = torch.device(device)
        self.precision = precision

    def new_cache(self, batch: int, limit: int) -> KVCache:
        """Eager attention reads only the stored tokens: one buffer of the full size, never grown."""
        return KVCache(
            self.cfg, batch, limit, initial=limit, device=self.net.embed_time.weight.device
        )

    def step(self, cache, k, goal, state, rtg, ctg, obs, prev_control):
        import torch

        dev = self.device
        t = lambda a: None if a is None else torch.as_tensor(a, device=dev)  # noqa: E731
        amp = torch.autocast(
            device_type=dev.type, dtype=torch.bfloat16, enabled=self.precision == "bf16"
        )
        with torch.inference_mode(), amp:
            u = self.net.decode(
                cache, k, t(goal), t(state), t(rtg), t(ctg), t(obs), t(prev_control)
            )
        return u.float().cpu().numpy()


class OnnxDecoder(Decoder):
    """The exported step run by ONNX Runtime with ``threads`` intra-op threads (CPU)."""

    name = "onnx"

    def __init__(self, cfg: ARTConfig, sessions: dict):
        super().__init__(cfg)
        self.sessions = sessions
        self.has_obs = bool(cfg.obs_dim)

    def new_cache(self, batch: int, limit: int) -> KVCache:
        """The graph reads whole buffers: grown in blocks, so that it never reads many free slots."""
        return KVCache(self.cfg, batch, limit, device="cpu")

    def step(self, cache, k, goal, state, rtg, ctg, obs, prev_control):
        feeds = {
            "t": np.array([k], dtype=np.int64),
            "goal": goal,
            "state": state,
            "rtg": rtg,
            "ctg": ctg,
        }
        if self.has_obs:
            feeds["obs"] = obs
        if k == 0:
            sess = self.sessions["first"]
        else:  # the whole buffer (contiguous, read in place); free slots are masked by the bias
            sess = self.sessions["next"]
            feeds["prev_control"] = prev_control
            for layer in range(self.cfg.n_layer):
                feeds[f"past_kT{layer}"] = cache.kT[layer]
                feeds[f"past_v{layer}"] = cache.v[layer]
            feeds["past_bias"] = cache.bias
        out = sess.run(None, feeds)
        L = self.cfg.n_layer
        cache.append(out[1 : 1 + L], out[1 + L :])
        return out[0]


def _step_graph(net: ART, variant: str):
    """``ART.step`` as a module with positional inputs in the order of :func:`_input_names` (what
    the exporter traces)."""
    import torch

    class StepGraph(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = net

        def forward(self, *inputs):
            d = dict(zip(_input_names(net.cfg, variant), inputs))
            L = net.cfg.n_layer
            past = None
            if variant == "next":
                past = (
                    [d[f"past_kT{i}"] for i in range(L)],
                    [d[f"past_v{i}"] for i in range(L)],
                    d["past_bias"],
                )
            u, kT, v = self.net.step(
                d["t"],
                d["goal"],
                d["state"],
                d["rtg"],
                d["ctg"],
                d.get("obs"),
                d.get("prev_control"),
                past,
            )
            return (u, *kT, *v)

    return StepGraph()


def _input_names(cfg: ARTConfig, variant: str) -> list[str]:
    names = ["t", "goal", "state", "rtg", "ctg"] + (["obs"] if cfg.obs_dim else [])
    if variant == "first":
        return names
    L = cfg.n_layer
    return (
        names
        + ["prev_control"]
        + [f"past_kT{i}" for i in range(L)]
        + [f"past_v{i}" for i in range(L)]
        + ["past_bias"]
    )


def _output_names(cfg: ARTConfig) -> list[str]:
    L = cfg.n_layer
    return ["u"] + [f"kT{i}" for i in range(L)] + [f"v{i}" for i in range(L)]


def _example(cfg: ARTConfig, variant: str, batch: int = 2, past: int = 7) -> tuple:
    import torch

    H, D = cfg.n_head, cfg.n_embd // cfg.n_head
    widths = {
        "goal": cfg.state_dim,
        "state": cfg.state_dim,
        "rtg": cfg.rtg_dim,
        "ctg": cfg.ctg_dim,
        "obs": cfg.obs_dim,
        "prev_control": cfg.control_dim,
    }
    out = []
    for name in _input_names(cfg, variant):
        if name == "t":
            out.append(torch.tensor([3], dtype=torch.long))
        elif name.startswith("past_kT"):
            out.append(torch.zeros(batch, H, D, past))
        elif name.startswith("past_v"):
            out.append(torch.zeros(batch, H, past, D))
        elif name == "past_bias":
            out.append(torch.zeros(past))
        else:
            out.append(torch.zeros(batch, widths[name]))
    return tuple(out)


def export(net: ART, variant: str) -> bytes:
    """The ONNX graph (bytes) of ``net.step`` for ``variant`` ("first" or "next")."""
    import warnings

    import torch

    names = _input_names(net.cfg, variant)
    dynamic = {n: {0: "B"} for n in names if n != "t"}  # every input's batch axis ...
    for n in names:  # ... and the cache length
        if n.startswith("past_kT"):
            dynamic[n] = {0: "B", 3: "P"}
        elif n.startswith("past_v"):
            dynamic[n] = {0: "B", 2: "P"}
        elif n == "past_bias":
            dynamic[n] = {0: "P"}
    dynamic.update({n: {0: "B"} for n in _output_names(net.cfg)})
    buf = io.BytesIO()
    graph = _step_graph(net, variant).eval()
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer notes
        torch.onnx.export(
            graph,
            _example(net.cfg, variant),
            buf,
            dynamo=False,
            input_names=names,
            output_names=_output_names(net.cfg),
            dynamic_axes=dynamic,
            opset_version=17,
        )
    return buf.getvalue()


def cache_key(weights_sha256: str, cfg: ARTConfig) -> str:
    """What a cached graph depends on: the weights, the config they are read with, the exporter's
    versions and the network's code. (The torch and onnx versions are read from their metadata:
    importing them takes seconds, and a cached graph needs only ONNX Runtime.)"""
    from importlib.metadata import version

    source = Path(__file__).with_name("network.py").read_bytes() + Path(__file__).read_bytes()
    parts = [
        weights_sha256,
        repr(sorted(cfg.to_dict().items())),
        version("torch"),
        version("onnx"),
        hashlib.sha256(source).hexdigest(),
    ]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:20]


def _state_sha256(net: ART) -> str:
    """The SHA-256 of a network's parameters (a checkpoint built in memory has no file checksum)."""
    h = hashlib.sha256()
    for name, t in net.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def cache_directories(checkpoint_dir: Path | None) -> list[Path]:
    """Where graphs are looked up and written, in order: next to the checkpoint, then the user cache."""
    user = (
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tradespace" / "compiled"
    )
    return ([Path(checkpoint_dir) / _CACHE_DIR] if checkpoint_dir is not None else []) + [user]


@dataclass
class _Built:
    paths: dict[str, Path]
    exported: bool  # whether this call exported (False: found on disk)
    graphs: dict[str, bytes]  # the bytes of each graph file, as checked (what the sessions read)


_MANIFEST_FORMAT = "tradespace.compiled-graphs"


def _graph_paths(d: Path, key: str) -> dict[str, Path]:
    return {v: d / f"decode-{key}-{v}.onnx" for v in _VARIANTS}


def manifest_path(graph: Path) -> Path:
    """The manifest of the cache entry that ``graph`` (one of its files) belongs to."""
    key = graph.name.removeprefix("decode-").rsplit("-", 1)[0]
    return graph.with_name(f"decode-{key}.json")


def _manifest(key: str, weights_sha256: str, graphs: dict[str, bytes]) -> str:
    entries = {
        v: {"file": f"decode-{key}-{v}.onnx", "sha256": hashlib.sha256(graphs[v]).hexdigest()}
        for v in _VARIANTS
    }
    doc = {"format": _MANIFEST_FORMAT, "key": key, "weights_sha256": weights_sha256}
    return json.dumps({**doc, "graphs": entries}, indent=1) + "\n"


def _checked_entry(d: Path, key: str) -> tuple[dict[str, bytes] | None, str]:
    """The graphs of ``d``'s entry for ``key`` where each hashes to what its manifest records for
    this key and variant: (graphs, ""); (None, "") where ``d`` holds no graph of the entry (a
    manifest alone: its graphs were removed, e.g. by another version's clean-up), and (None, why)
    where it holds one that fails the check."""
    paths = _graph_paths(d, key)
    manifest = manifest_path(paths["first"])
    if not any(p.exists() for p in paths.values()):
        return None, ""
    try:
        doc = json.loads(manifest.read_bytes())
    except FileNotFoundError:
        return None, f"{d}: the entry {key} has no manifest"
    except (OSError, ValueError) as exc:
        return None, f"{manifest}: unreadable ({type(exc).__name__})"
    if not isinstance(doc, dict) or doc.get("format") != _MANIFEST_FORMAT or doc.get("key") != key:
        return None, f"{manifest}: not the manifest of the entry {key}"
    graphs = {}
    for v, path in paths.items():
        entry = (doc.get("graphs") or {}).get(v) if isinstance(doc.get("graphs"), dict) else None
        if not isinstance(entry, dict) or entry.get("file") != path.name:
            return None, f"{manifest}: no {v} graph recorded as {path.name}"
        try:
            data = path.read_bytes()
        except OSError as exc:
            return None, f"{path}: {exc.strerror or type(exc).__name__}"
        if hashlib.sha256(data).hexdigest() != entry.get("sha256"):
            return None, f"{path}: does not match the SHA-256 its manifest records"
        graphs[v] = data
    return graphs, ""


def _reexporting(why: str) -> None:
    log.warning(
        "tradespace: the cached decoding graph failed its check (%s); exporting it again",
        " ".join(why.split())[:300],
    )


def prepare(ckpt, weights_sha256: str, force: bool = False) -> _Built:
    """The two graph files of a loaded checkpoint, read from the first directory whose entry passes
    its check (:func:`_checked_entry`), else exported from its network (built only then) and
    written now, with one logged line where an entry failed its check (``force``: export and write
    again, e.g. over a graph ONNX Runtime cannot read)."""
    checkpoint_dir = ckpt.directory
    key = cache_key(weights_sha256, ckpt.config)
    dirs = cache_directories(checkpoint_dir)
    for d in dirs if not force else []:
        graphs, why = _checked_entry(d, key)
        if graphs is not None:
            return _Built(_graph_paths(d, key), False, graphs)
        if why:  # a damaged or foreign entry: export again (over it, where its directory is first)
            _reexporting(why)
            break
    graphs = {v: export(ckpt.net, v) for v in _VARIANTS}
    errors = []
    for d in dirs:
        paths = _graph_paths(d, key)
        manifest = manifest_path(paths["first"])
        try:
            d.mkdir(parents=True, exist_ok=True)
            for v in _VARIANTS:
                atomic_write_bytes(paths[v], graphs[v])
            atomic_write_bytes(manifest, _manifest(key, weights_sha256, graphs).encode())
            # this checkpoint's own directory: its older entries are stale
            if checkpoint_dir is not None and d == dirs[0]:
                ours = {*paths.values(), manifest}
                for old in [*d.glob("decode-*.onnx"), *d.glob("decode-*.json")]:
                    if old not in ours:
                        old.unlink(missing_ok=True)
            return _Built(paths, True, graphs)
        except OSError as exc:
            errors.append(f"{d}: {exc.strerror or exc}")
    raise OSError("cannot write the exported graph to " + "; ".join(errors))


class _WrongGraph(ValueError):
    """A graph whose inputs or outputs are not those of its variant (another model's, or swapped)."""


def _sessions(cfg: ARTConfig, graphs: dict[str, bytes], threads: int) -> dict:
    """An ONNX Runtime session per variant, read from the checked bytes, its inputs and outputs
    those of the variant for ``cfg`` (else :class:`_WrongGraph`)."""
    sessions = {}
    for v, data in graphs.items():
        sess = _session(data, threads)
        names = (
            [i.name for i in sess.get_inputs()],
            [o.name for o in sess.get_outputs()],
        )
        if names != (_input_names(cfg, v), _output_names(cfg)):
            raise _WrongGraph(f"the {v} graph's inputs or outputs are not those of this model")
        sessions[v] = sess
    return sessions


def _session(graph: bytes, threads: int):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads)
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3  # errors only
    return ort.InferenceSession(graph, so, providers=["CPUExecutionProvider"])


# Below this batch size "auto" runs the exported step (the eager step is dispatch-bound at small
# batches; above it, eager torch's multi-threaded GEMMs over the cache win): measured with
# benchmarks/bench_mission.py, docs/decisions/0008-onnx-decoding-step.md. Both run the same ART.step.
ONNX_MAX_BATCH = 32


def decoder(
    ckpt,
    batch: int,
    backend: str = "auto",
    device: str = "cpu",
    precision: str = "fp32",
    threads: int = 1,
) -> Decoder:
    """The decoder of a loaded checkpoint for ``batch`` sequences. ``backend``: "onnx" (ONNX
    Runtime, CPU, fp32, ``threads`` intra-op threads), "eager" (torch on ``device``), or "auto":
    ONNX Runtime where it is the faster (CPU, fp32, batch < ``ONNX_MAX_BATCH``) and works, for a
    checkpoint loaded from disk, else eager, with one logged line if the export or ONNX Runtime
    failed."""
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    cpu32 = str(device).split(":")[0] == "cpu" and precision == "fp32"
    if backend == "onnx" and not cpu32:
        raise InputError(
            f"the onnx backend runs on the CPU in fp32, not on {device} in {precision}; use eager"
        )
    # a checkpoint built in memory (training's closed-loop selection) changes with every step: an
    # export would be paid at each call and left in the user cache
    on_disk = bool(ckpt.weights_sha256)
    if backend == "eager" or (
        backend == "auto" and (not cpu32 or batch >= ONNX_MAX_BATCH or not on_disk)
    ):
        return EagerDecoder(ckpt.net, device, precision)
    try:
        key = ("onnx", int(threads))
        if key not in ckpt.runtime:  # built once per loaded checkpoint
            sha = ckpt.weights_sha256 or _state_sha256(ckpt.net)
            built = prepare(ckpt, sha)
            try:
                sessions = _sessions(ckpt.config, built.graphs, threads)
            except Exception as exc:  # noqa: BLE001 - a cached graph ONNX Runtime cannot use
                if built.exported:
                    raise
                _reexporting(f"{built.paths['first'].parent}: {type(exc).__name__}: {exc}")
                built = prepare(ckpt, sha, force=True)
                sessions = _sessions(ckpt.config, built.graphs, threads)
            ckpt.runtime[key] = sessions
        return OnnxDecoder(ckpt.config, ckpt.runtime[key])
    # the checkpoint itself is bad (its weights do not fit its config): no fallback
    except TradespaceError:
        raise
    except Exception as exc:  # noqa: BLE001 - any export or runtime failure: the eager step still works
        if backend == "onnx":
            raise
        log.warning(
            "tradespace: the compiled decoding step is unavailable (%s); using eager torch",
            " ".join(f"{type(exc).__name__}: {exc}".split())[:300],
        )
        return EagerDecoder(ckpt.net, device, precision)
