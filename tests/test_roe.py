"""ROE definitions: exact inverses and exact RTN round trips across the orbital domain."""

import numpy as np
import pytest

from tradespace import roe
from tradespace.orbits import OrbitalElements, wrap_to_pi

ECCENTRICITIES = [1e-4, 1e-3, 0.05, 0.2, 0.35, 0.7]
INCLINATIONS = [
    1e-3,
    0.9,
    np.pi / 2,
    2.5,
    np.pi - 1e-3,
]  # near-equatorial, prograde, polar, retrograde


def _chief(e, i, M=5.0):
    return OrbitalElements(8.0e6, e, i, 6.2, 6.25, M)


def _assert_same_elements(x: OrbitalElements, y: OrbitalElements, atol_angle=1e-11):
    np.testing.assert_allclose(x.a, y.a, rtol=1e-13)
    np.testing.assert_allclose(x.e, y.e, atol=1e-13)
    np.testing.assert_allclose(x.i, y.i, atol=1e-13)
    for name in ("raan", "argp", "M"):
        np.testing.assert_allclose(
            wrap_to_pi(getattr(x, name) - getattr(y, name)), 0, atol=atol_angle
        )


@pytest.mark.parametrize("kind", roe.KINDS)
@pytest.mark.parametrize("e", ECCENTRICITIES)
@pytest.mark.parametrize("i", INCLINATIONS)
def test_elements_roe_elements(kind, e, i):
    chief = _chief(e, i)
    # Deputy angles straddle 2π relative to the chief (Ω 6.2 → 0.0002, ω 6.25 → 0.0003).
    deputy = OrbitalElements(
        chief.a + 120.0,
        e * (1 + 3e-3) + 2e-5,
        i + 2e-5,
        chief.raan + 0.0832,
        chief.argp + 0.0335,
        chief.M - 0.004,
    )
    x = roe.from_elements(chief, deputy, kind)
    assert x.shape == (6,) and np.all(np.isfinite(x))
    _assert_same_elements(roe.to_elements(chief, x, kind), deputy, atol_angle=1e-9)


@pytest.mark.parametrize("kind", roe.KINDS)
@pytest.mark.parametrize("e", ECCENTRICITIES)
@pytest.mark.parametrize("i", INCLINATIONS)
def test_roe_rtn_roe(kind, e, i):
    chief = _chief(e, i, M=2 * np.pi - 1e-7)  # mean anomaly about to wrap
    # δi_y = sin i · δΩ: scaled with sin i so that a near-equatorial chief still gets a small δΩ.
    x = np.array([-2e-5, 3e-4, 4e-5, -1.5e-5, 2.5e-5, -1e-5 * np.sin(i)])
    rtn = roe.to_rtn(chief, x, kind)
    assert rtn.shape == (6,)
    assert 10.0 < np.linalg.norm(rtn[:3]) < 1e4  # metres-to-km separations, as in the scenarios
    back = roe.from_rtn(chief, rtn, kind)
    np.testing.assert_allclose(back, x, rtol=0, atol=2e-12)


def test_batched_maps_match_loop(rng):
    n = 64
    chief = OrbitalElements(
        rng.uniform(6.8e6, 1.1e7, n),
        rng.uniform(1e-3, 0.35, n),
        rng.uniform(0.1, 3.0, n),
        rng.uniform(0, 6.28, n),
        rng.uniform(0, 6.28, n),
        rng.uniform(0, 6.28, n),
    )
    x = rng.normal(scale=1e-4, size=(n, 6))
    for kind in roe.KINDS:
        batch = roe.to_rtn(chief, x, kind)
        # atol: the RTN position is a difference of two 10⁴ km ECI positions, each exact to a few ulp
        # (2e-9 m; numpy's SIMD and scalar sin/cos differ by one): 3e-8 m is ~10 ulp of either
        for j in (0, 17, 63):
            np.testing.assert_allclose(
                batch[j], roe.to_rtn(chief[j], x[j], kind), rtol=1e-13, atol=3e-8
            )


def test_wrapping_gives_small_roe_not_two_pi():
    chief = OrbitalElements(7e6, 0.01, 1.0, 1e-6, 1e-6, 1e-6)
    deputy = OrbitalElements(7e6, 0.01, 1.0, 2 * np.pi - 1e-6, 2 * np.pi - 1e-6, 2 * np.pi - 1e-6)
    for kind in roe.KINDS:
        x = roe.from_elements(chief, deputy, kind)
        assert np.all(np.abs(x) < 1e-5), (kind, x)


def test_singular_and_unknown_inputs_are_refused():
    with pytest.raises(ValueError, match="circular"):
        roe.to_elements(OrbitalElements(7e6, 0.0, 1.0, 0, 0, 0), np.zeros(6), "eroe")
    with pytest.raises(ValueError, match="equatorial"):
        roe.to_elements(OrbitalElements(7e6, 0.01, 0.0, 0, 0, 0), np.zeros(6), "qns")
    with pytest.raises(ValueError, match="unknown ROE kind"):
        roe.from_elements(_chief(0.1, 1.0), _chief(0.1, 1.0), "cartesian")


def test_linear_change_of_variables_is_nonsingular_and_consistent():
    for e in [0.01, 0.2, 0.6]:
        chief = _chief(e, 1.1)
        ref = roe.element_jacobian(chief, "eroe") @ np.linalg.inv(
            roe.element_jacobian(chief, "qns")
        )
        np.testing.assert_allclose(roe.qns_to_eroe_matrix(chief), ref, atol=1e-12)
    # As e → 0 the matrix tends to the identity up to the η² scalings: no 1/e blow-up.
    m0 = roe.qns_to_eroe_matrix(_chief(0.0, 1.1))
    np.testing.assert_allclose(m0, np.eye(6), atol=1e-15)
    # It is the linearization of the nonlinear maps: small deputy offsets agree to second order.
    chief = _chief(0.3, 1.1)
    dq = np.array([1e-6, -2e-6, 1.5e-6, 1e-6, -1e-6, 2e-6])
    deputy = roe.to_elements(chief, dq, "qns")
    de = roe.from_elements(chief, deputy, "eroe")
    np.testing.assert_allclose(de, roe.qns_to_eroe_matrix(chief) @ dq, atol=1e-10)


@pytest.mark.parametrize("e", [1e-3, 0.05, 0.2])
def test_eroe_mean_anomaly_offset_is_the_inverse_s(e):
    """The ΔM the start-state check reads is the one the exact inverse puts on the deputy, and it
    grows as 1/e for a fixed a·δe (the reason near-circular targets are flagged)."""
    chief = _chief(e, 0.9)
    x = (
        np.array([-15.1, -300.0, 53.1, -19.6, 3.05, -0.18]) * 1e3 / chief.a
    )  # the paper's start, a·eROE km
    dM = roe.eroe_mean_anomaly_offset(chief, x)
    deputy = roe.to_elements(chief, x, "eroe")
    np.testing.assert_allclose(wrap_to_pi(deputy.M - chief.M), wrap_to_pi(dM), atol=1e-12)
    np.testing.assert_allclose(
        dM * e / np.sqrt(1 - e**2),
        roe.eroe_mean_anomaly_offset(_chief(0.5, 0.9), x) * 0.5 / np.sqrt(1 - 0.25),
        rtol=1e-12,
    )
    with pytest.raises(ValueError, match="circular"):
        roe.eroe_mean_anomaly_offset(_chief(0.0, 0.9), x)
