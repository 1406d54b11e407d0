"""The Autonomous Rendezvous Transformer: a causal GPT over per-step token groups.

Each step k contributes the tokens [g_k, x_k, r_k, c_k, (o_k), u_k], each embedded by its own
linear layer, plus a learned timestep embedding shared by the step's tokens. A causal transformer
(pre-LayerNorm blocks, ``F.scaled_dot_product_attention``, ReLU MLP as in the paper) reads them.
Two linear heads: the control head at the token just before u_k predicts u_k; the state head at
u_k predicts x_{k+1}.

Padding: trajectories of different horizons are right-padded. Under causal attention a real token
never attends to a later (padded) one, so predictions on real steps are exactly those of the
trajectory alone; the loss masks the padded steps.

Decoding is one function, :meth:`ART.step`: step k's new tokens ([u_{k-1}, g_k, x_k, r_k, c_k,
(o_k)]; no u at k = 0) attend to the cached keys and values of every earlier token and to each other
(causally), and the step returns the control and the new tokens' keys and values, which the caller
appends to its :class:`KVCache`. The cache is read, never written, inside the step: that makes the
step a pure function of arrays, so the same code runs eagerly in torch and, exported once, in ONNX
Runtime (:mod:`tradespace.model.compiled`) with the cache as inputs and the new keys as outputs.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from tradespace.model.cache import KVCache
from tradespace.model.config import PRESETS, ARTConfig, preset

__all__ = [
    "ART",
    "ARTConfig",
    "KVCache",
    "PRESETS",
    "preset",
]  # the config and the cache live beside, torch-free


class CausalSelfAttention(nn.Module):
    def __init__(self, cfg: ARTConfig):
        super().__init__()
        assert cfg.n_embd % cfg.n_head == 0
        self.n_head, self.n_embd = cfg.n_head, cfg.n_embd
        self.qkv = nn.Linear(cfg.n_embd, 3 * cfg.n_embd)
        self.proj = nn.Linear(cfg.n_embd, cfg.n_embd)
        self.dropout = cfg.attn_dropout
        self.resid_drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Causal self-attention over the whole sequence (training): x (B, T, C) → (B, T, C)."""
        B, T, C = x.shape
        q, k, v = self.qkv(x).split(C, dim=2)
        q, k, v = (t.view(B, T, self.n_head, C // self.n_head).transpose(1, 2) for t in (q, k, v))
        drop = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, dropout_p=drop, is_causal=True)
        return self.resid_drop(self.proj(y.transpose(1, 2).contiguous().view(B, T, C)))

    def step(
        self,
        x: torch.Tensor,
        past: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None,
        n_tokens: int,
        last_only: bool,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """T = ``n_tokens`` new tokens per sequence, as rows x (B·T, C), against the cache ``past`` =
        (kT (B, heads, d, P), v (B, heads, P, d), bias (P,)) or None (nothing cached). Returns
        (output rows (B·T, C), or (B, C) with ``last_only``: the last new token's only; the new keys
        transposed (B, heads, d, T); the new values (B, heads, T, d)).

        Scores against the past and against the new tokens are computed apart and share one
        softmax: the same numbers as attention over the concatenation, without copying the cache.
        Tokens travel as 2-D rows (the linear layers are then single GEMMs with their bias) and
        shapes and slices are written with constants (T, C, heads, d) and −1 for the batch, so that
        an exported graph has no shape arithmetic (each such node costs ONNX Runtime µs per call)."""
        T, H, C = n_tokens, self.n_head, self.n_embd
        D = C // H
        q, k, v = self.qkv(x).split(C, dim=1)
        q = q.reshape(-1, T, H, D).transpose(1, 2)
        kT = k.reshape(-1, T, H, D).permute(0, 2, 3, 1)
        v = v.reshape(-1, T, H, D).transpose(1, 2)
        causal = torch.full((T, T), float("-inf"), device=x.device).triu(1)  # additive mask
        if last_only:
            q, causal = q[:, :, -1:], causal[-1:]
        q = q * (1.0 / math.sqrt(D))
        s_new = q @ kT + causal
        if past is None:
            y = torch.softmax(s_new, dim=-1) @ v
        else:
            past_kT, past_v, bias = past
            s_past = q @ past_kT + bias
            p = torch.softmax(torch.cat([s_past, s_new], dim=-1), dim=-1)
            y = p[..., :-T] @ past_v + p[..., -T:] @ v
        y = y.transpose(1, 2).reshape(-1, C)
        return self.proj(y), kT, v


class Block(nn.Module):
    def __init__(self, cfg: ARTConfig):
        super().__init__()
        self.ln1 = nn.LayerNorm(cfg.n_embd)
        self.attn = CausalSelfAttention(cfg)
        self.ln2 = nn.LayerNorm(cfg.n_embd)
        self.mlp = nn.Sequential(
            nn.Linear(cfg.n_embd, 4 * cfg.n_embd),
            nn.ReLU(),
            nn.Linear(4 * cfg.n_embd, cfg.n_embd),
            nn.Dropout(cfg.dropout),
        )

    def forward(self, x):
        x = x + self.attn(self.ln1(x))
        return x + self.mlp(self.ln2(x))

    def step(self, x, past, n_tokens: int, last_only: bool):
        """:meth:`CausalSelfAttention.step` through the block, on rows x (B·T, C): (output rows, new
        kT, new v); with ``last_only`` the output is the last token's of each sequence, (B, C)."""
        a, kT, v = self.attn.step(self.ln1(x), past, n_tokens, last_only)
        x = (x.reshape(-1, n_tokens, self.attn.n_embd)[:, -1] if last_only else x) + a
        return x + self.mlp(self.ln2(x)), kT, v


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
    def _context_tokens(self, goal, state, rtg, ctg, obs, time):
        """(..., n_ctx, H): the step's tokens before u, in order [g, x, r, c, (o)]; inputs (..., ·),
        ``time`` the timestep embedding (..., H) or anything that broadcasts to it."""
        parts = [
            self.embed_goal(goal),
            self.embed_state(state),
            self.embed_rtg(rtg),
            self.embed_ctg(ctg),
        ]
        if self.embed_obs is not None:
            parts.append(self.embed_obs(obs))
        return torch.stack(parts, dim=-2) + time[..., None, :]

    def forward(self, goal, state, rtg, ctg, obs, control):
        """Teacher-forced pass. Inputs (B, N, ·) normalized; returns (u_hat (B,N,3), x_next_hat (B,N,6))."""
        B, N, _ = state.shape
        self.cfg.check_horizon(N)
        time = self.embed_time(torch.arange(N, device=state.device))  # (N, H), shared by the batch
        ctx = self._context_tokens(goal, state, rtg, ctg, obs, time)
        u_tok = (self.embed_control(control) + time)[:, :, None, :]
        T = self.cfg.tokens_per_step
        tokens = torch.cat([ctx, u_tok], dim=2).reshape(B, N * T, -1)
        h = self.drop(self.ln_in(tokens))
        for block in self.blocks:
            h = block(h)
        h = self.ln_out(h).reshape(B, N, T, -1)
        return self.head_control(h[:, :, T - 2]), self.head_state(h[:, :, T - 1])

    # ----- incremental decoding ------------------------------------------------------------------
    def step(self, t, goal, state, rtg, ctg, obs=None, prev_control=None, past=None):
        """One decoding step, a pure function (eval mode). ``t``: the step index k (a long tensor of
        shape (1,)); step k's inputs (B, ·), normalized; ``prev_control``: u_{k-1} (B, 3), None at
        k = 0; ``past``: the cache, (kT per layer (B, heads, d, P), v per layer (B, heads, P, d),
        bias (P,): 0 for a stored token, −inf for a free slot), None at k = 0.

        Returns (u_k normalized (B, 3), the new tokens' keys transposed per layer (B, heads, d, T),
        their values per layer (B, heads, T, d)). The last layer computes only the token the
        control head reads.
        """
        tokens = self._context_tokens(
            goal, state, rtg, ctg, obs, self.embed_time(t)
        )  # (B, n_ctx, H)
        if prev_control is not None:
            u_tok = self.embed_control(prev_control) + self.embed_time(t - 1)
            tokens = torch.cat([u_tok[:, None], tokens], dim=1)
        n_tokens = self.cfg.tokens_per_step - (
            prev_control is None
        )  # a constant: no shape arithmetic in a graph
        h = self.ln_in(tokens).reshape(-1, self.cfg.n_embd)  # rows (B·T, H)
        keys, values = [], []
        for layer, block in enumerate(self.blocks):
            mine = None if past is None else (past[0][layer], past[1][layer], past[2])
            h, kT, v = block.step(h, mine, n_tokens, last_only=layer == len(self.blocks) - 1)
            keys.append(kT)
            values.append(v)
        return self.head_control(self.ln_out(h)), keys, values

    def new_cache(self, batch: int, limit: int | None = None) -> KVCache:
        """An empty cache for ``batch`` sequences of at most ``limit`` tokens (default the context)."""
        return KVCache(self.cfg, batch, limit, device=self.embed_time.weight.device)

    @torch.no_grad()
    def decode(
        self, cache: KVCache, k: int, goal, state, rtg, ctg, obs=None, prev_control=None
    ) -> torch.Tensor:
        """:meth:`step` in eager torch on ``cache`` (appended to): feed u_{k-1} (``prev_control``,
        normalized (B, 3); None at k = 0) and step k's tokens (each (B, ·)); return u_k (B, 3)."""
        if (k == 0) != (prev_control is None):
            raise ValueError("prev_control is required for k > 0 and must be None at k = 0")
        t = torch.full((1,), k, dtype=torch.long, device=state.device)
        u, kT, v = self.step(
            t, goal, state, rtg, ctg, obs, prev_control, cache.past() if cache.length else None
        )
        cache.append([x.float() for x in kT], [x.float() for x in v])
        return u
