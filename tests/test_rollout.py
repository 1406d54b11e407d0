"""The batched rollout: feasible, closed on the waypoint, any batch order, the closings, zem models."""

import json
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("torch")

from model_helpers import TINY  # noqa: E402

from tradespace import scenarios  # noqa: E402
from tradespace.dynamics import stack  # noqa: E402
from tradespace.errors import InputError  # noqa: E402
from tradespace.model import checkpoint  # noqa: E402
from tradespace.model.rollout import rollout  # noqa: E402
from tradespace.model.tokens import drift_to_end, tokenize  # noqa: E402
from tradespace.model.train import TRAIN_PRESETS, train  # noqa: E402
from tradespace.optimize import solve_cvx  # noqa: E402


def test_rollout_is_dynamically_feasible_closes_the_terminal_and_batches(tiny_model):
    out, _ = tiny_model
    ckpt = checkpoint.load(out)
    problems = [scenarios.sample("leo", 21, i) for i in (0, 1)] + [
        scenarios.sample("leo", 5, 3, n_steps=30)
    ]
    rtg0 = np.array([solve_cvx(p).cost for p in problems])
    res = rollout(ckpt, problems, rtg0)
    for b, p in enumerate(problems):
        lin = p.dynamics()
        n = p.n_steps
        x, u = res.states[b, :n], res.controls[b, :n]
        for k in range(n - 1):
            np.testing.assert_allclose(x[k + 1], lin.stm[k] @ (x[k] + lin.cim[k] @ u[k]), atol=1e-6)
        np.testing.assert_allclose(x[-1] + lin.cim[-1] @ u[-1], p.xf, atol=1e-6)
        assert np.all(res.controls[b, n:] == 0)
        alone = rollout(ckpt, [p], rtg0[b : b + 1])
        np.testing.assert_allclose(
            alone.controls[0, :n], u, rtol=1e-3, atol=1e-4
        )  # float32 rounding, fed back
    raw = rollout(ckpt, problems, rtg0, close_terminal=0)
    np.testing.assert_allclose(raw.terminal_error, res.terminal_error)
    assert res.tensor().shape == (3, max(p.n_steps for p in problems), 9)
    np.testing.assert_array_equal(res.tensor()[..., :6], res.states)
    again = rollout(
        ckpt, problems, rtg0
    )  # c₁ of each trajectory (the LTV model's), the same on a rerun
    from tradespace.optimize.model import Model

    for b, p in enumerate(problems):
        n = p.n_steps
        safety = Model.build(p, "linear").safety
        c1 = safety.evaluate(again.states[b, :n], again.controls[b, :n]).c1
        assert c1 == safety.evaluate(res.states[b, :n], res.controls[b, :n]).c1
    assert np.all(
        res.dv <= res.dv_raw + np.linalg.norm(res.controls - raw.controls, axis=2).sum(1) + 1e-9
    )
    three = rollout(ckpt, problems, rtg0, close_terminal=3)  # only the last 3 impulses corrected
    for b, p in enumerate(problems):
        np.testing.assert_allclose(
            three.controls[b, : p.n_steps - 3], raw.controls[b, : p.n_steps - 3]
        )
    # mixed precision changes the controls only slightly and still closes the terminal exactly
    half = rollout(ckpt, problems, rtg0, precision="bf16")
    np.testing.assert_allclose(half.dv, res.dv, rtol=0.05)
    for b, p in enumerate(problems):
        n = p.n_steps
        np.testing.assert_allclose(
            half.states[b, n - 1] + p.dynamics().cim[-1] @ half.controls[b, n - 1], p.xf, atol=1e-6
        )
    with pytest.raises(ValueError, match="precision"):
        rollout(ckpt, problems, rtg0, precision="fp8")
    with pytest.raises(ValueError, match="closing"):
        rollout(ckpt, problems, rtg0, closing="magic")


def test_a_batch_in_any_order_of_horizons_gives_each_trajectory_its_own_rollout(
    tiny_model, monkeypatch
):
    """The rollout sorts its batch by horizon and drops finished rows (and their cache) as it goes:
    the result must still come back in the caller's order, each row as if rolled out alone."""
    from tradespace.model import compiled

    out, _ = tiny_model
    ckpt = checkpoint.load(out)
    problems = [scenarios.sample("leo", 5, 3, n_steps=n) for n in (12, 30, 20)] + [
        scenarios.sample("leo", 21, 0)
    ]
    rtg0 = np.array([solve_cvx(p).cost for p in problems])
    for backend in ("eager", "onnx"):
        cls = compiled.EagerDecoder if backend == "eager" else compiled.OnnxDecoder
        decoded, step = [], cls.step
        monkeypatch.setattr(
            cls,
            "step",
            lambda self, cache, k, goal, *rest, _s=step: (
                decoded.append(len(goal)),
                _s(self, cache, k, goal, *rest),
            )[1],
        )
        res = rollout(ckpt, problems, rtg0, backend=backend)
        n_all = np.array([p.n_steps for p in problems])  # only the rows still flying are decoded
        assert decoded == [int(np.sum(n_all > k)) for k in range(n_all.max())]
        np.testing.assert_array_equal(res.n_steps, [p.n_steps for p in problems])
        swapped = rollout(ckpt, problems[::-1], rtg0[::-1], backend=backend)
        for b, p in enumerate(problems):
            n = p.n_steps
            alone = rollout(ckpt, [p], rtg0[b : b + 1], backend=backend)
            np.testing.assert_allclose(
                res.controls[b, :n], alone.controls[0, :n], rtol=1e-3, atol=1e-4
            )
            np.testing.assert_allclose(
                swapped.controls[len(problems) - 1 - b], res.controls[b], rtol=1e-3, atol=1e-4
            )
            np.testing.assert_allclose(
                res.states[b, n - 1] + p.dynamics().cim[-1] @ res.controls[b, n - 1],
                p.xf,
                atol=1e-6,
            )
            assert np.all(res.controls[b, n:] == 0) and np.all(res.states[b, n:] == 0)


def test_the_least_dv_closing_keeps_the_burn_pattern_and_adds_less_than_least_norm():
    """Both closings reach the waypoint exactly; least-dv re-balances ART's burns (idle epochs stay
    nearly idle) and delivers less Δv than the least-norm correction, which fires at every epoch,
    and its reweighted steps deliver less than one step."""
    ckpt = checkpoint.load(checkpoint.shipped("elliptic"))
    problems = [scenarios.sample("elliptic", 4242, i) for i in range(8)]
    lins = [p.dynamics() for p in problems]
    rtg0 = np.array([solve_cvx(p, lin).cost for p, lin in zip(problems, lins)])
    raw = rollout(ckpt, problems, rtg0, lins, close_terminal=0)
    closed = {c: rollout(ckpt, problems, rtg0, lins, closing=c) for c in ("least-norm", "least-dv")}
    for res in closed.values():
        np.testing.assert_allclose(res.dv_raw, raw.dv)  # the same rollout before its closing
        for b, (p, lin) in enumerate(zip(problems, lins)):
            n = p.n_steps
            np.testing.assert_allclose(
                res.states[b, n - 1] + lin.cim[-1] @ res.controls[b, n - 1], p.xf, atol=1e-5
            )
    assert np.mean(closed["least-dv"].dv) < np.mean(closed["least-norm"].dv)
    idle = (
        np.linalg.norm(raw.controls, axis=2) < 1e-3 * raw.controls.max()
    )  # epochs ART leaves idle
    added = {c: np.linalg.norm(r.controls, axis=2)[idle].sum() for c, r in closed.items()}
    # the share of the added Δv that lands on idle epochs: a closing that fires at every epoch,
    # as least-norm does, gives 1; least-dv keeps ART's idle epochs nearly idle
    assert added["least-dv"] < 0.5 * added["least-norm"]
    one_step = rollout(ckpt, problems, rtg0, lins, closing="least-dv", closing_steps=1)
    assert np.mean(closed["least-dv"].dv) < np.mean(
        one_step.dv
    )  # the elliptic model's default: 4 steps
    for bad in (0, 2.5, True):
        with pytest.raises(InputError, match="closing_steps"):
            rollout(ckpt, problems[:1], rtg0[:1], lins[:1], closing_steps=bad)


def test_a_zem_model_is_fed_in_the_rollout_the_observation_it_was_trained_on(
    tiny_data, tmp_path, monkeypatch
):
    from tradespace.model import compiled

    out = tmp_path / "zem"
    tcfg = replace(
        TRAIN_PRESETS["cpu"], batch_size=8, warmup_steps=0, eval_every=10, checkpoint_every=10
    )
    train(
        tiny_data,
        out,
        max_steps=10,
        progress=False,
        model_config=replace(TINY, zem=True),
        train_config=tcfg,
    )
    ckpt = checkpoint.load(out)
    assert ckpt.config.zem and ckpt.config.obs_dim == 6 and ckpt.config.tokens_per_step == 6
    assert json.loads((out / "config.json").read_text())["model"]["zem"] is True
    fed = []
    real = compiled.decoder

    def spy(*args, **kwargs):
        dec = real(*args, **kwargs)
        step = dec.step
        dec.step = lambda cache, k, goal, state, rtg, ctg, obs, prev: (
            fed.append(obs.copy()),
            step(cache, k, goal, state, rtg, ctg, obs, prev),
        )[1]
        return dec

    monkeypatch.setattr(compiled, "decoder", spy)
    problems = [scenarios.sample("leo", 21, 0), scenarios.sample("leo", 5, 3, n_steps=30)]
    res = rollout(ckpt, problems, np.array([solve_cvx(p).cost for p in problems]), close_terminal=0)
    n = res.n_steps
    mask = np.arange(n.max())[None, :] < n[:, None]
    stm, _ = stack([p.dynamics() for p in problems])
    tok = tokenize(
        res.states,
        res.controls,
        np.zeros(mask.shape, bool),
        mask,
        np.stack([p.xf for p in problems]),
        ckpt.norm,
        drift=drift_to_end(stm, n),
    )
    np.testing.assert_allclose(np.stack(fed, axis=1)[mask], tok.obs[mask], rtol=1e-5, atol=1e-6)
