"""Shared by the model's tests: the tiny network's config and random network inputs."""

import torch

from tradespace.model.network import ARTConfig

TINY = ARTConfig(n_layer=2, n_head=2, n_embd=32, dropout=0.0, attn_dropout=0.0, context=50)
"""A two-layer network small enough to train in seconds (the tiny_model fixture's)."""


def random_inputs(B, N, obs_dim=0, seed=0):
    """Seeded standard-normal network inputs for B sequences of N steps (obs None if obs_dim is 0)."""
    g = torch.Generator().manual_seed(seed)
    r = lambda d: torch.randn(B, N, d, generator=g)  # noqa: E731
    return dict(
        goal=r(6), state=r(6), rtg=r(2), ctg=r(1), obs=r(obs_dim) if obs_dim else None, control=r(3)
    )
