"""The passive-safety uncertainty model (tradespace.optimize.uncertainty): the risk quantile, the
navigation σ's interpolation, the Gates execution covariance with its blend at small burns, and
the derivatives of both that the safety gradients use (tests/reference/safety.py)."""

import numpy as np
import pytest
from reference.safety import (
    execution_quadratic_gradient,
    navigation_covariance,
    navigation_variance_rate,
)

from tradespace.optimize.uncertainty import execution_covariance, navigation_std, risk_quantile
from tradespace.scenarios import Uncertainty


def test_risk_quantile():
    """q(0.5) = 0 (the deterministic constraint); Δ outside (0, 1) is refused."""
    assert risk_quantile(0.5) == 0.0
    with pytest.raises(ValueError):
        risk_quantile(0.0)


def test_navigation_interpolation_hand_values():
    unc = Uncertainty()
    np.testing.assert_allclose(
        navigation_std(500.0, unc), [0.05, 2.0, 1.0, 1.0, 1.0, 1.0], rtol=1e-12
    )
    np.testing.assert_allclose(
        navigation_std(20e3, unc), [0.8, 80.0, 0.8, 0.4, 0.4, 0.8], rtol=1e-12
    )
    # ρ = 5 km: s = (4/9) s1 + (5/9) s2
    np.testing.assert_allclose(
        navigation_std(5e3, unc), [11 / 30, 20.0, 50.8 / 9, 5.6, 5.6, 50.8 / 9], rtol=1e-12
    )
    # the ends of the linear part are continuous
    np.testing.assert_allclose(navigation_std(1e3, unc), 1e3 * np.array(unc.s2), rtol=1e-12)
    np.testing.assert_allclose(navigation_std(1e4, unc), 1e4 * np.array(unc.s1), rtol=1e-12)
    cov = navigation_covariance(np.array([500.0, 5e3]), unc)
    assert cov.shape == (2, 6, 6)
    np.testing.assert_allclose(
        np.diagonal(cov, axis1=-2, axis2=-1), navigation_std(np.array([500.0, 5e3]), unc) ** 2
    )
    assert np.count_nonzero(cov - np.diagonal(cov, axis1=-2, axis2=-1)[..., None] * np.eye(6)) == 0


def test_covariance_sensitivities_match_differences():
    """The two derivatives the gradient adds for Σ_{k,0}: of Σ_nav's diagonal in the range, and of
    wᵀ Σ_exe(u) w in the burn, from zero through the blend to large burns."""
    unc = Uncertainty()
    rho = np.array([300.0, 1.5e3, 4e3, 9.9e3, 2e4])  # both sides of ρ2 = 1 km and ρ1 = 10 km
    h = 1e-3
    fd = (navigation_std(rho + h, unc) ** 2 - navigation_std(rho - h, unc) ** 2) / (2 * h)
    np.testing.assert_allclose(navigation_variance_rate(rho, unc), fd, rtol=1e-7)
    rng = np.random.default_rng(5)
    w = rng.normal(size=(6, 3))
    u = rng.normal(size=(6, 3)) * np.array([0.0, 1e-4, 2e-3, 1e-2, 0.3, 2.0])[:, None]
    grad = execution_quadratic_gradient(u, w, unc)
    fd = np.empty_like(u)
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1e-8

        def q(v):
            return np.einsum("na,nab,nb->n", w, execution_covariance(v, unc), w)

        fd[:, j] = (q(u + e) - q(u - e)) / 2e-8
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    assert np.all(grad[0] == 0.0)  # at u = 0 the covariance is stationary (isotropic, even in u)


def test_gates_covariance():
    unc = Uncertainty()
    u = np.array([0.3, -0.4, 1.2])  # |u| = 1.3 m/s
    a_m = unc.sigma_m1**2 + unc.sigma_m2**2 * 1.69
    b_p = unc.sigma_p1**2 + unc.sigma_p2**2 * 1.69
    w = 1.69 / (1.69 + unc.sigma_m1**2)  # blend towards isotropic, ≈ 1 for a real burn
    iso = (a_m + 2 * b_p) / 3
    cov = execution_covariance(u, unc)
    np.testing.assert_allclose(cov, cov.T, rtol=0, atol=0)
    assert np.trace(cov) == pytest.approx(a_m + 2 * b_p, rel=1e-12)
    uh = u / 1.3
    assert uh @ cov @ uh == pytest.approx(w * a_m + (1 - w) * iso, rel=1e-12)
    assert uh @ cov @ uh == pytest.approx(a_m, rel=1e-5)  # Gates, to 1e-5, for a 1.3 m/s burn
    perp = np.cross(uh, [1.0, 0, 0])
    perp /= np.linalg.norm(perp)
    assert perp @ cov @ perp == pytest.approx(w * b_p + (1 - w) * iso, rel=1e-12)
    np.testing.assert_allclose(cov @ uh, (uh @ cov @ uh) * uh, rtol=1e-12)  # û is an eigenvector
    # zero burns: isotropic with the same trace
    a0, b0 = unc.sigma_m1**2, unc.sigma_p1**2
    np.testing.assert_allclose(
        execution_covariance(np.zeros(3), unc), (a0 + 2 * b0) / 3 * np.eye(3), rtol=1e-12
    )
    batch = execution_covariance(np.stack([u, np.zeros(3)]), unc)
    assert batch.shape == (2, 3, 3)
    np.testing.assert_allclose(batch[0], cov)


def test_gates_covariance_is_continuous_at_zero_burn():
    """Tiny burns in opposite or orthogonal directions give nearly the same covariance (the raw
    Gates model would flip a 20:1 anisotropy with the direction of a 1e-7 m/s solver residue)."""
    unc = Uncertainty()
    dirs = np.eye(3)
    for mag in (1e-7, 1e-5):
        covs = execution_covariance(mag * dirs, unc)
        spread = np.max(np.abs(covs - covs[0]))
        assert spread < 1e-3 * np.max(np.abs(covs)) * (mag / 1e-5) ** 2 + 1e-18
    # and it is Gates for burns well above the 2 mm/s magnitude noise
    big = execution_covariance(np.array([0.05, 0, 0]), unc)
    a_m = unc.sigma_m1**2 + unc.sigma_m2**2 * 0.05**2
    assert big[0, 0] == pytest.approx(a_m, rel=3e-3)
