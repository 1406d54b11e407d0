"""The ART network: padded batches, causality, and the KV-cache decoding step against the full pass."""

from dataclasses import replace

import pytest

torch = pytest.importorskip("torch")

from model_helpers import TINY, random_inputs  # noqa: E402

from tradespace.model.network import ART  # noqa: E402


@pytest.mark.parametrize("obs_dim", [0, 10])
def test_padded_batch_equals_each_alone(obs_dim):
    torch.manual_seed(0)
    model = ART(replace(TINY, obs_dim=obs_dim)).eval()
    full = random_inputs(3, 20, obs_dim)
    lengths = [20, 13, 7]
    batch = {k: (None if v is None else v.clone()) for k, v in full.items()}
    for b, n in enumerate(lengths):  # garbage in the padding must not matter
        for v in batch.values():
            if v is not None:
                v[b, n:] = 1e3
    u_b, x_b = model(**batch)
    for b, n in enumerate(lengths):
        alone = {k: (None if v is None else v[b : b + 1, :n]) for k, v in full.items()}
        u_a, x_a = model(**alone)
        torch.testing.assert_close(u_b[b, :n], u_a[0], rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(x_b[b, :n], x_a[0], rtol=1e-5, atol=1e-5)


def test_causality_later_tokens_never_change_earlier_predictions():
    torch.manual_seed(1)
    model = ART(TINY).eval()
    inp = random_inputs(2, 15)
    u0, x0 = model(**inp)
    k = 9
    for name in ("goal", "state", "rtg", "ctg", "control"):
        mod = {n: v.clone() for n, v in inp.items() if v is not None}
        mod["obs"] = None
        mod[name][:, k:] += 5.0
        u1, x1 = model(**mod)
        torch.testing.assert_close(u1[:, :k], u0[:, :k])
        # the control at step k is predicted before u_k is seen
        if name == "control":
            torch.testing.assert_close(u1[:, k], u0[:, k])
            torch.testing.assert_close(x1[:, :k], x0[:, :k])
        else:
            assert not torch.allclose(u1[:, k], u0[:, k])


def test_kv_cache_decoding_equals_the_full_pass():
    torch.manual_seed(2)
    model = ART(replace(TINY, obs_dim=10)).eval()
    inp = random_inputs(3, 12, 10)
    u_full, _ = model(**inp)
    cache = model.new_cache(3)
    for k in range(12):
        u_k = model.decode(
            cache,
            k,
            inp["goal"][:, k],
            inp["state"][:, k],
            inp["rtg"][:, k],
            inp["ctg"][:, k],
            inp["obs"][:, k],
            None if k == 0 else inp["control"][:, k - 1],
        )
        torch.testing.assert_close(u_k, u_full[:, k], rtol=1e-5, atol=1e-5)
    assert cache.length == 12 * 6 - 1
