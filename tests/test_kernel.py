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
