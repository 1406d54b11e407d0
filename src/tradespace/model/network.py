"""The Autonomous Rendezvous Transformer: a causal GPT over per-step token groups.

Each step k contributes the tokens [g_k, x_k, r_k, c_k, (o_k), u_k], each embedded by its own
linear layer, plus a learned timestep embedding shared by the step's tokens. A causal transformer
(pre-LayerNorm blocks, ``F.scaled_dot_product_attention``, ReLU MLP as in the paper) reads them.
Two linear heads: the control head at the token just before u_k predicts u_k; the state head at
u_k predicts x_{k+1}.

Padding: trajectories of different horizons are right-padded. Under causal attention a real token
never attends to a later (padded) one, so predictions on real steps are exactly those of the
trajectory alone; the loss masks the padded steps. Decoding uses a key/value cache
(:class:`KVCache`): one incremental call per step ([u_{k-1}, g_k, x_k, r_k, c_k, (o_k)]), no
recomputation of the prefix.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import torch
import torch.nn as nn
import torch.nn.functional as F

from tradespace.errors import InputError
from tradespace.model.tokens import exact_fields, is_number, shown


@dataclass(frozen=True)
class ARTConfig:
    """Model size and regularization; ``obs_dim`` is 10 for the elliptic scenario, 0 for LEO."""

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

    @property
    def tokens_per_step(self) -> int:
        return 6 if self.obs_dim else 5

    def check_horizon(self, n_steps: int, dt_s: float | None = None, what: str = "the horizon") -> None:
        """Refuse a horizon the model cannot see at once (InputError): N ≤ ``context`` steps. With
        ``dt_s`` (s) the message also gives the longest flight time (N−1)·Δt the model covers.
        The one place this rule lives: training, rollout and every command call it."""
        if int(n_steps) > self.context:
            limit = "" if dt_s is None else (f", i.e. t_f <= {(self.context - 1) * dt_s / 3600:.2f} h "
                                             f"at Δt = {dt_s:g} s")
            raise InputError(f"{what} ({int(n_steps)} steps) exceeds the model's context of {self.context} steps"
                             + limit)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ARTConfig":
        """The config a checkpoint's ``model`` object describes, validated (InputError, a ValueError,
        naming the field, its value and the rule): every field present and no other; the sizes are
        integers ≥ 1 (not bools, not 128.5); n_embd divisible by n_head; the dropouts in [0, 1);
        obs_dim 0 or 10 and the token widths those of the tokens (6, 3, 2, 1): nothing else fits
        :mod:`tradespace.model.tokens` and the rollout."""
        exact_fields(cls, d, "model config")
        for name in ("n_layer", "n_head", "n_embd", "context"):
            _require_int(name, d[name], 1)
        if d["n_embd"] % d["n_head"]:
            raise InputError(f"model.n_head = {d['n_head']}: must divide model.n_embd = {d['n_embd']}")
        for name in ("dropout", "attn_dropout"):
            v = d[name]
            if not is_number(v) or not 0.0 <= v < 1.0:
                raise InputError(f"model.{name} = {shown(v)}: must be a number in [0, 1)")
        for name, allowed in _TOKEN_WIDTHS.items():
            _require_int(name, d[name], 0)
            if d[name] not in allowed:
                rule = " or ".join(map(str, allowed))
                raise InputError(f"model.{name} = {d[name]}: must be {rule} (the width of its tokens)")
        return cls(**{k: float(v) if k in ("dropout", "attn_dropout") else v for k, v in d.items()})


# The token widths the tokens and the rollout produce (tokens.py: states and goals 6, controls 3,
# reward-to-go 2, constraint-to-go 1, observation 10 or none).
_TOKEN_WIDTHS: dict[str, tuple[int, ...]] = {"obs_dim": (0, 10), "state_dim": (6,), "control_dim": (3,),
                                             "rtg_dim": (2,), "ctg_dim": (1,)}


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


def preset(name: str, obs_dim: int = 0) -> ARTConfig:
    if name not in PRESETS:
        raise InputError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    return replace(PRESETS[name], obs_dim=obs_dim)


class KVCache:
    """Keys and values of every layer for the tokens decoded so far.

    Buffers (B, heads, capacity, head_dim) are allocated on the first write and filled in place:
    growing them by concatenation copied the whole prefix every call and was half the rollout time.
    """

    def __init__(self, n_layer: int, capacity: int):
        self.capacity = capacity
        self.k: list[torch.Tensor | None] = [None] * n_layer
        self.v: list[torch.Tensor | None] = [None] * n_layer
        self.length = 0  # tokens stored (the same in every layer once a call has finished)

    def append(self, layer: int, k: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Store T new keys/values (B, heads, T, d) after ``self.length``; return all keys/values so far."""
        B, H, T, D = k.shape
        if self.k[layer] is None:
            self.k[layer] = k.new_empty(B, H, self.capacity, D)
            self.v[layer] = v.new_empty(B, H, self.capacity, D)
        end = self.length + T
        if end > self.capacity:
            raise ValueError(f"KV cache full: {end} tokens > capacity {self.capacity}")
        self.k[layer][:, :, self.length:end] = k
        self.v[layer][:, :, self.length:end] = v
        return self.k[layer][:, :, :end], self.v[layer][:, :, :end]


class CausalSelfAttention(nn.Module):
    def __init__(self, cfg: ARTConfig):
        super().__init__()
        assert cfg.n_embd % cfg.n_head == 0
        self.n_head = cfg.n_head
        self.qkv = nn.Linear(cfg.n_embd, 3 * cfg.n_embd)
        self.proj = nn.Linear(cfg.n_embd, cfg.n_embd)
        self.dropout = cfg.attn_dropout
        self.resid_drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, cache: KVCache | None = None, layer: int = 0,
                last_only: bool = False) -> torch.Tensor:
        """x (B, T, C) → (B, T, C); with ``last_only`` only the last token's output (B, 1, C) is
        computed (its keys and values are still cached for every token)."""
        B, T, C = x.shape
        q, k, v = self.qkv(x).split(C, dim=2)
        q, k, v = (t.view(B, T, self.n_head, C // self.n_head).transpose(1, 2) for t in (q, k, v))
        drop = self.dropout if self.training else 0.0
        if cache is None:
            y = F.scaled_dot_product_attention(q, k, v, dropout_p=drop, is_causal=True)
        else:
            past = cache.length
            k, v = cache.append(layer, k, v)
            if last_only:  # the last new token sees every position: no mask, the fused path
                q = q[:, :, -1:]
                y = F.scaled_dot_product_attention(q, k, v, dropout_p=drop)
            else:  # new token j (absolute position past + j) sees every position ≤ past + j
                allowed = (torch.arange(past + T, device=x.device)[None, :]
                           <= (past + torch.arange(T, device=x.device))[:, None])
                y = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed, dropout_p=drop)
        y = y.transpose(1, 2).contiguous().view(B, y.shape[2], C)
        return self.resid_drop(self.proj(y))


class Block(nn.Module):
    def __init__(self, cfg: ARTConfig):
        super().__init__()
        self.ln1 = nn.LayerNorm(cfg.n_embd)
        self.attn = CausalSelfAttention(cfg)
        self.ln2 = nn.LayerNorm(cfg.n_embd)
        self.mlp = nn.Sequential(nn.Linear(cfg.n_embd, 4 * cfg.n_embd), nn.ReLU(),
                                 nn.Linear(4 * cfg.n_embd, cfg.n_embd), nn.Dropout(cfg.dropout))

    def forward(self, x, cache=None, layer=0, last_only=False):
        a = self.attn(self.ln1(x), cache, layer, last_only)
        x = (x[:, -1:] if last_only else x) + a
        return x + self.mlp(self.ln2(x))


class ART(nn.Module):
    """Causal transformer over [g, x, r, c, (o), u] per step; see the module docstring."""

    def __init__(self, cfg: ARTConfig):
        super().__init__()
        self.cfg = cfg
        H = cfg.n_embd
        self.embed_goal = nn.Linear(cfg.state_dim, H)
        self.embed_state = nn.Linear(cfg.state_dim, H)
        self.embed_rtg = nn.Linear(cfg.rtg_dim, H)
        self.embed_ctg = nn.Linear(cfg.ctg_dim, H)
        self.embed_obs = nn.Linear(cfg.obs_dim, H) if cfg.obs_dim else None
        self.embed_control = nn.Linear(cfg.control_dim, H)
        self.embed_time = nn.Embedding(cfg.context, H)
        self.ln_in = nn.LayerNorm(H)
        self.drop = nn.Dropout(cfg.dropout)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.n_layer))
        self.ln_out = nn.LayerNorm(H)
        self.head_control = nn.Linear(H, cfg.control_dim)
        self.head_state = nn.Linear(H, cfg.state_dim)
        self.apply(self._init)
        for name, p in self.named_parameters():  # GPT-2 scaled init of the residual projections
            if name.endswith("proj.weight") or name.endswith("mlp.2.weight"):
                nn.init.normal_(p, mean=0.0, std=0.02 / math.sqrt(2 * cfg.n_layer))

    @staticmethod
    def _init(m):
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, mean=0.0, std=0.02)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Embedding):
            nn.init.normal_(m.weight, mean=0.0, std=0.02)

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters())

    # ----- token assembly ----------------------------------------------------------------------
    def _context_tokens(self, goal, state, rtg, ctg, obs, t_idx):
        """(B, S, n_ctx, H): the step's tokens before u, in order [g, x, r, c, (o)]."""
        parts = [self.embed_goal(goal), self.embed_state(state), self.embed_rtg(rtg), self.embed_ctg(ctg)]
        if self.embed_obs is not None:
            parts.append(self.embed_obs(obs))
        time = self.embed_time(t_idx)[..., None, :]
        return torch.stack(parts, dim=2) + time

    def _run(self, tokens, cache=None, last_only=False):
        """Transformer over tokens (B, T, H); ``last_only``: the last layer computes only the last
        token's output (the one the control head reads), the rest only feed their keys/values."""
        h = self.drop(self.ln_in(tokens))
        for layer, block in enumerate(self.blocks):
            h = block(h, cache, layer, last_only and layer == len(self.blocks) - 1)
        if cache is not None:
            cache.length += tokens.shape[1]
        return self.ln_out(h)

    def forward(self, goal, state, rtg, ctg, obs, control):
        """Teacher-forced pass. Inputs (B, N, ·) normalized; returns (u_hat (B,N,3), x_next_hat (B,N,6))."""
        B, N, _ = state.shape
        self.cfg.check_horizon(N)
        t_idx = torch.arange(N, device=state.device).expand(B, N)
        ctx = self._context_tokens(goal, state, rtg, ctg, obs, t_idx)
        u_tok = (self.embed_control(control) + self.embed_time(t_idx))[:, :, None, :]
        T = self.cfg.tokens_per_step
        tokens = torch.cat([ctx, u_tok], dim=2).reshape(B, N * T, -1)
        h = self._run(tokens).reshape(B, N, T, -1)
        return self.head_control(h[:, :, T - 2]), self.head_state(h[:, :, T - 1])

    # ----- incremental decoding ------------------------------------------------------------------
    def new_cache(self) -> KVCache:
        return KVCache(self.cfg.n_layer, self.cfg.context * self.cfg.tokens_per_step)

    @torch.no_grad()
    def decode(self, cache: KVCache, k: int, goal, state, rtg, ctg, obs=None, prev_control=None) -> torch.Tensor:
        """One decoding step: feed u_{k-1} (``prev_control``, normalized (B, 3); None at k = 0) and
        step k's context tokens (each (B, ·)) in one call; return the predicted normalized u_k (B, 3).

        One call per step instead of two (u_{k-1}, then the context) halves the attention passes
        over the cache; the final layer computes only the token the control head reads.
        """
        B = state.shape[0]
        if (k == 0) != (prev_control is None):
            raise ValueError("prev_control is required for k > 0 and must be None at k = 0")
        t_idx = torch.full((B, 1), k, dtype=torch.long, device=state.device)
        tokens = self._context_tokens(goal[:, None], state[:, None], rtg[:, None], ctg[:, None],
                                      None if obs is None else obs[:, None], t_idx)[:, 0]
        if prev_control is not None:
            u_tok = self.embed_control(prev_control) + self.embed_time(t_idx[:, 0] - 1)
            tokens = torch.cat([u_tok[:, None], tokens], dim=1)
        h = self._run(tokens, cache, last_only=True)
        return self.head_control(h[:, -1])
