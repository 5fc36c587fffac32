import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(params=["float64", "float32"])
def dtype(request):
    return np.dtype(request.param)


def tol_for(dtype, f64, f32):
    """Explicit tolerance per dtype (float32 carries ~7 digits)."""
    return f64 if np.dtype(dtype) == np.float64 else f32
