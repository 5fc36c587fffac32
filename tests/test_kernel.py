import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mpsas_jax import lattice_constants, weight

# the lattice-constant table of docs/method.md (Koshizuka's values), four decimals
TABLE = [
    (2, 2.1, 6.5397, 1.3884, 12),
    (2, 3.1, 18.9764, 2.4485, 28),
    (2, 4.0, 35.6092, 3.7071, 44),
    (3, 2.1, 14.4186, 1.7017, 32),
    (3, 3.1, 54.3212, 3.2434, 122),
]


@pytest.mark.parametrize("d,re,n0,lam,count", TABLE)
def test_lattice_constants_match_table(d, re, n0, lam, count):
    got = lattice_constants(d, re)
    assert got[0] == pytest.approx(n0, abs=5e-5)
    assert got[1] == pytest.approx(lam, abs=5e-5)
    assert got[2] == count


def test_weight_values_and_cutoff():
    re = 2.1
    r2 = jnp.array([0.0, 1.0, 4.0, 2.1**2, 9.0])
    w = weight(r2, re)
    np.testing.assert_allclose(w, [0.0, 1.1, 0.05, 0.0, 0.0], atol=1e-12)


def test_weight_gradient_finite_at_zero():
    g = jax.grad(lambda r2: weight(r2, 2.1))(0.0)
    assert np.isfinite(g)


def test_bad_radius_raises():
    with pytest.raises(ValueError, match="re/l0 must be > 0"):
        lattice_constants(2, -1.0)


def test_wendland_weight_is_r_times_the_c2_kernel_slope():
    """``WendlandWeight`` is ``-r W'(r)/20`` for Wendland's C2 ``W = (1-q)^4 (1+4q)``
    (checked against jax's derivative of W), 0 at ``r = 0`` and from ``re`` on, with a finite
    derivative at 0; its ``lattice_sum`` is the sum over the square lattice."""
    from mpsas_jax.kernel import MPSWeight, WendlandWeight

    re = 3.0
    r = jnp.array([0.3, 1.0, 1.7, 2.5, 2.99])

    def big_w(x):
        q = x / re
        return (1 - q) ** 4 * (1 + 4 * q)

    slope = jax.vmap(jax.grad(big_w))(r)
    np.testing.assert_allclose(WendlandWeight()(r**2, re), -r * slope / 20, rtol=1e-12)
    assert float(WendlandWeight()(jnp.array(0.0), re)) == 0.0
    assert float(WendlandWeight()(jnp.array(re**2), re)) == 0.0
    assert np.isfinite(float(jax.grad(lambda x: WendlandWeight()(x, re))(0.0)))
    pts = np.stack(np.meshgrid(np.arange(-10, 11), np.arange(-10, 11)), -1).reshape(-1, 2)
    r2 = (pts**2).sum(-1).astype(float)
    for radius in (re, 4.5):
        expected = float(np.sum(WendlandWeight()(jnp.asarray(r2), radius)))
        assert WendlandWeight().lattice_sum(2, radius) == pytest.approx(expected, rel=1e-12)
    assert MPSWeight().lattice_sum(2, 2.1) == lattice_constants(2, 2.1)[0]
