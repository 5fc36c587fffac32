import os

import jax
import numpy as np
import pytest
from hypothesis import settings

jax.config.update("jax_enable_x64", True)

# Property tests are derandomized by default, so every run (CI's included) draws the same
# examples and a failure is repeatable; HYPOTHESIS_PROFILE=explore draws new ones. Failing
# examples found while exploring are pinned with @example in the tests.
settings.register_profile("repeatable", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture(params=["float64", "float32"])
def dtype(request):
    return np.dtype(request.param)


def tol_for(dtype, f64, f32):
    """Explicit tolerance per dtype (float32 carries ~7 digits)."""
    return f64 if np.dtype(dtype) == np.float64 else f32


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop the compiled programs of each test module when it ends: the suite compiles a few
    hundred, and holding all of them exhausts the memory of a 24 GiB machine (LLVM then fails
    to allocate)."""
    yield
    import importlib

    # the modules (the package re-exports a function named simulate)
    importlib.import_module("mpsas_jax.simulate")._CHUNKS.clear()
    importlib.import_module("mpsas_jax.differentiable")._PLANS.clear()
    jax.clear_caches()
