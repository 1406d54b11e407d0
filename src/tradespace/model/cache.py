"""The key/value cache of ART's decoding (:class:`KVCache`): numpy buffers on the CPU, which both
the eager torch step and the exported graph read (torch is imported only for the eager step's
views or another device's tensors)."""

from __future__ import annotations

import numpy as np

from tradespace.model.config import ARTConfig


class KVCache:
    """Keys and values of every layer for the tokens decoded so far, float32, one buffer per layer:
    keys transposed, ``kT[l]`` (B, heads, head_dim, capacity), values ``v[l]`` (B, heads,
    capacity, head_dim), and ``bias`` (capacity,): 0 where a token is stored, −inf after the last
    one (the additive attention mask of the free slots). On the CPU the buffers are numpy arrays
    (torch reads them in place through ``torch.from_numpy``; small numpy writes cost ~1 µs where a
    torch indexing op costs tens), on another device torch tensors there.

    Keys are kept transposed so that scores are one matmul against a buffer, and each layer has its
    own buffer so that an exported graph reads each one in place (a slice of a stacked buffer would
    be copied every step). The buffers grow in blocks of ``initial`` tokens up to ``limit``:
    attention over the whole buffer then reads at most ``initial`` free slots per sequence.
    """

    def __init__(
        self,
        cfg: ARTConfig,
        batch: int,
        limit: int | None = None,
        initial: int = 64,
        device="cpu",
    ):
        self.cfg = cfg
        self.batch = int(batch)
        self.limit = cfg.context * cfg.tokens_per_step if limit is None else int(limit)
        self.device = device  # "cpu" (numpy buffers) or a torch device
        self._cpu = str(device).split(":")[0] == "cpu"
        self.length = 0  # tokens stored
        self.block = int(initial)
        self.kT: list = []
        self.v: list = []
        self._alloc(min(initial, self.limit))

    def _zeros(self, shape):
        if self._cpu:
            return np.zeros(shape, np.float32)
        import torch

        return torch.zeros(shape, device=self.device)

    def _alloc(self, capacity: int) -> None:
        H, D, n = self.cfg.n_head, self.cfg.n_embd // self.cfg.n_head, self.length
        kT = [self._zeros((self.batch, H, D, capacity)) for _ in range(self.cfg.n_layer)]
        v = [self._zeros((self.batch, H, capacity, D)) for _ in range(self.cfg.n_layer)]
        for layer in range(len(self.kT)):
            kT[layer][..., :n] = self.kT[layer][..., :n]
            v[layer][:, :, :n] = self.v[layer][:, :, :n]
        self.bias = self._zeros((capacity,)) - float("inf")
        self.bias[:n] = 0.0
        self.kT, self.v = kT, v

    @property
    def capacity(self) -> int:
        return int(self.bias.shape[0])

    def past(self) -> tuple[list, list, object]:
        """Torch views of the stored tokens only: (kT per layer, v per layer, bias), P = ``length``
        (the eager step's; the exported one reads the whole numpy buffers)."""
        import torch

        n = self.length
        t = torch.from_numpy if self._cpu else (lambda a: a)
        return [t(k[..., :n]) for k in self.kT], [t(v[:, :, :n]) for v in self.v], t(self.bias[:n])

    def keep(self, count: int) -> None:
        """Keep only the first ``count`` sequences (views of the buffers, no copy): the rollout
        orders its batch by horizon, so the trajectories whose horizon has ended are the last rows,
        and later steps no longer decode (nor attend over the caches of) finished ones."""
        self.kT = [k[:count] for k in self.kT]
        self.v = [v[:count] for v in self.v]
        self.batch = int(count)

    def append(self, kT_new, v_new) -> None:
        """Store T new tokens per layer: ``kT_new[l]`` (B, heads, head_dim, T), ``v_new[l]`` (B,
        heads, T, head_dim), arrays or tensors."""
        T = kT_new[0].shape[-1]
        end = self.length + T
        if end > self.limit:
            raise ValueError(f"KV cache full: {end} tokens > limit {self.limit}")
        if end > self.capacity:
            self._alloc(
                min(
                    self.limit, self.capacity + self.block * -(-(end - self.capacity) // self.block)
                )
            )
        for layer in range(self.cfg.n_layer):
            k, v = kT_new[layer], v_new[layer]
            if self._cpu and not isinstance(
                k, np.ndarray
            ):  # a torch tensor from the eager step: torch's
                import torch  # strided copy into the numpy buffer is ~2.5x numpy's at B = 256

                torch.from_numpy(self.kT[layer])[..., self.length : end].copy_(k)
                torch.from_numpy(self.v[layer])[:, :, self.length : end].copy_(v)
                continue
            self.kT[layer][..., self.length : end] = k
            self.v[layer][:, :, self.length : end] = v
        self.bias[self.length : end] = 0.0
        self.length = end
