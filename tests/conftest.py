import os
import shutil
import tempfile

# One persistent compilation cache for the whole run, in a fresh temporary folder: the two
# xdist workers and the subprocesses (CLI runs, notebook kernels) inherit it from the
# environment, so a program compiled in one process (the default Sod chunk, say) is read back
# in the others instead of compiled again. Nothing outlives the run. A cache given in the
# environment is used as it is.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="mpsas-jax-tests-")
    os.environ["MPSAS_TESTS_OWN_CACHE"] = os.environ["JAX_COMPILATION_CACHE_DIR"]
# every program, not only those that took a second or more to compile: the modules release
# JAX's in-memory caches as they end (below), and the small programs many tests share would
# otherwise be compiled again in each
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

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
    """Drop JAX's own caches of compiled programs when each test module ends: the suite
    compiles a few hundred, and holding all of them exhausts the memory of a 24 GiB machine
    (LLVM then fails to allocate). The package's compiled chunks stay: their cache is bounded
    (``mpsas_jax.caches``), and later modules reuse them."""
    yield
    jax.clear_caches()


# Test files in order of their measured serial time (seconds, 2-core CPU), the longest first:
# the two workers of ``pytest -n 2 --dist loadfile`` take files in this order, so that no long
# file starts last while the other worker idles. Files not listed run after these.
_FILE_SECONDS = {
    "test_differentiable.py": 135,
    "test_cli.py": 100,
    "test_multigrid.py": 100,
    "test_shock_tube.py": 100,
    "test_three_d.py": 80,
    "test_operators.py": 70,
    "test_checkpoint.py": 70,
    "test_extrapolated_surface.py": 65,
    "test_damping.py": 55,
    "test_finite_sound_speed.py": 45,
    "test_neighbors.py": 60,
    "test_properties.py": 50,
    "test_sweep.py": 45,
    "test_liquid.py": 45,
    "test_acoustics.py": 35,
    "test_pressure.py": 30,
    "test_extending.py": 30,
    "test_state.py": 30,
    "test_recompilation.py": 25,
    "test_notebooks.py": 25,
    "test_timestep.py": 25,
    "test_effects.py": 20,
    "test_blast.py": 20,
    "test_switch.py": 20,
}


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: -_FILE_SECONDS.get(item.path.name, 0))  # stable within a file


# Compilation time per test, reported at the end of the run (``pytest -s`` or the terminal
# summary): on a 2-core CPU compilation is a large share of the suite's time, and this says
# which tests pay it.
_COMPILE = {"test": None, "total": 0.0, "per_test": {}}
_COMPILE_EVENTS = (
    "/jax/core/compile/backend_compile_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
)


def _on_duration(name, secs, **_):
    if name in _COMPILE_EVENTS:
        _COMPILE["total"] += secs
        t = _COMPILE["test"]
        _COMPILE["per_test"][t] = _COMPILE["per_test"].get(t, 0.0) + secs


jax.monitoring.register_event_duration_secs_listener(_on_duration)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _COMPILE["test"] = item.nodeid
    yield
    _COMPILE["test"] = None


def pytest_terminal_summary(terminalreporter):
    if not _COMPILE["per_test"]:
        return
    tr = terminalreporter
    tr.section("compilation time (XLA, in this process)")
    tr.write_line(f"total {_COMPILE['total']:.1f} s")
    top = sorted(_COMPILE["per_test"].items(), key=lambda kv: -kv[1])[:15]
    for nodeid, secs in top:
        tr.write_line(f"{secs:7.1f} s  {nodeid}")


def pytest_unconfigure(config):
    own = os.environ.get("MPSAS_TESTS_OWN_CACHE")
    if own and "PYTEST_XDIST_WORKER" not in os.environ:  # the controller removes it, last
        shutil.rmtree(own, ignore_errors=True)
