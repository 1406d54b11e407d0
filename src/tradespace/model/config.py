"""ART's size and regularization (:class:`ARTConfig`) and its presets: what a checkpoint's
config.json describes, readable without torch (a checkpoint is checked and its graph run by ONNX
Runtime before any torch network is built; :mod:`tradespace.model.checkpoint`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from tradespace.errors import InputError
from tradespace.model.tokens import OBS_DIM, ZEM_DIM, exact_fields, is_number, shown


@dataclass(frozen=True)
class ARTConfig:
    """Model size and regularization. ``obs_dim``: the width of o_k, 10 for the elliptic scenario
    (the chief's elements), 0 for LEO, plus 6 when ``zem`` (the zero-effort miss is observed;
    :mod:`tradespace.model.tokens`)."""

    n_layer: int = 3
    n_head: int = 4
    n_embd: int = 128
    dropout: float = 0.1  # embeddings, residual branches, MLP
    attn_dropout: float = 0.1  # on the attention weights (GPT-2's attn_pdrop)
    context: int = 50  # steps
    obs_dim: int = 0
    state_dim: int = 6
    control_dim: int = 3
    rtg_dim: int = 2
    ctg_dim: int = 1
    zem: bool = False

    @property
    def tokens_per_step(self) -> int:
        return 6 if self.obs_dim else 5

    def check_horizon(
        self, n_steps: int, dt_s: float | None = None, what: str = "the horizon"
    ) -> None:
        """Refuse a horizon the model cannot see at once (InputError): N ≤ ``context`` steps. With
        ``dt_s`` (s) the message also gives the longest flight time (N−1)·Δt the model covers.
        The one place this rule lives: training, rollout and every command call it."""
        if int(n_steps) > self.context:
            limit = (
                ""
                if dt_s is None
                else (f", i.e. t_f <= {(self.context - 1) * dt_s / 3600:.2f} h at Δt = {dt_s:g} s")
            )
            raise InputError(
                f"{what} ({int(n_steps)} steps) exceeds the model's context of {self.context} steps"
                + limit
            )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ARTConfig:
        """The config a checkpoint's ``model`` object describes, validated (InputError, a ValueError,
        naming the field, its value and the rule): every field present and no other; the sizes are
        integers ≥ 1 (not bools, not 128.5); n_embd divisible by n_head; the dropouts in [0, 1);
        ``zem`` a bool (absent in checkpoints written before it existed: False); obs_dim 0 or 10
        (plus 6 with ``zem``) and the token widths those of the tokens (6, 3, 2, 1): nothing else
        fits :mod:`tradespace.model.tokens` and the rollout."""
        d = {"zem": False, **d} if isinstance(d, dict) else d
        exact_fields(cls, d, "model config")
        if not isinstance(d["zem"], bool):
            raise InputError(f"model.zem = {shown(d['zem'])}: must be true or false")
        for name in ("n_layer", "n_head", "n_embd", "context"):
            _require_int(name, d[name], 1)
        if d["n_embd"] % d["n_head"]:
            raise InputError(
                f"model.n_head = {d['n_head']}: must divide model.n_embd = {d['n_embd']}"
            )
        for name in ("dropout", "attn_dropout"):
            v = d[name]
            if not is_number(v) or not 0.0 <= v < 1.0:
                raise InputError(f"model.{name} = {shown(v)}: must be a number in [0, 1)")
        for name, allowed in _TOKEN_WIDTHS.items():
            _require_int(name, d[name], 0)
            if name == "obs_dim" and d["zem"]:
                allowed = tuple(w + ZEM_DIM for w in allowed)
            if d[name] not in allowed:
                rule = " or ".join(map(str, allowed))
                raise InputError(
                    f"model.{name} = {d[name]}: must be {rule} (the width of its tokens)"
                )
        return cls(**{k: float(v) if k in ("dropout", "attn_dropout") else v for k, v in d.items()})


# The token widths the tokens and the rollout produce (tokens.py: states and goals 6, controls 3,
# reward-to-go 2, constraint-to-go 1, observation 10 or none, plus the zero-effort miss's 6 with zem).
_TOKEN_WIDTHS: dict[str, tuple[int, ...]] = {
    "obs_dim": (0, OBS_DIM),
    "state_dim": (6,),
    "control_dim": (3,),
    "rtg_dim": (2,),
    "ctg_dim": (1,),
}


def _require_int(name: str, v, minimum: int) -> None:
    """``v`` is an int (not a bool, not 128.5, not "3") ≥ ``minimum``, else InputError."""
    if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
        raise InputError(f"model.{name} = {shown(v)}: must be an integer >= {minimum}")


PRESETS: dict[str, ARTConfig] = {
    # The paper's appendix table (≈ 11 M parameters).
    "paper": ARTConfig(n_layer=6, n_head=6, n_embd=384, dropout=0.1, context=50),
    # Small enough to train on a 2-core CPU in minutes (docs/model.md has the measurements). No
    # dropout on the attention weights: on the CPU it forces the unfused attention path and the
    # dropout mask alone took a quarter of each training step.
    "cpu": ARTConfig(n_layer=3, n_head=4, n_embd=128, dropout=0.1, attn_dropout=0.0, context=50),
}


def preset(name: str, obs_dim: int = 0, zem: bool = False) -> ARTConfig:
    if name not in PRESETS:
        raise InputError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    return replace(PRESETS[name], obs_dim=obs_dim, zem=zem)
