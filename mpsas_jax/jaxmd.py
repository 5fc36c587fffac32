"""jax-md's neighbour lists (``jax_md.partition``) without the eager imports of its package.

``import jax_md`` runs the package's ``__init__``, which imports every submodule; one of them
(``jax_md.rigid_body``) builds its example shapes with ``jax.numpy`` at import time, about 120
small XLA compilations. On a 2-core CPU that makes ``import jax_md`` take 8-9 s, against 0.1 s
for ``jax_md.partition`` and the three modules it needs (``util``, ``space``, ``dataclasses``).

:func:`partition` registers the ``jax_md`` package without running its ``__init__`` and imports
``jax_md.partition`` alone. The package then imports any other submodule the first time it is
used (``jax_md.energy``, ``from jax_md import simulate``: a module ``__getattr__``, PEP 562), so
code that uses jax-md after ``import mpsas_jax`` works as before. If ``jax_md`` was imported
already, that module is used as it is.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types

__all__ = ["partition"]


def _lazy_package() -> types.ModuleType:
    """The ``jax_md`` package module, its submodules imported on first attribute access."""
    spec = importlib.util.find_spec("jax_md")
    if spec is None or spec.submodule_search_locations is None:
        raise ImportError("mpsas_jax needs jax-md (pip install jax-md)")
    package = importlib.util.module_from_spec(spec)

    def __getattr__(name):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return importlib.import_module(f"jax_md.{name}")  # also binds it on the package
        except ModuleNotFoundError as exc:
            if exc.name != f"jax_md.{name}":
                raise
            raise AttributeError(f"module 'jax_md' has no attribute {name!r}") from None

    package.__getattr__ = __getattr__
    return package


def partition() -> types.ModuleType:
    """``jax_md.partition``, importing only what it needs when ``jax_md`` is not loaded yet."""
    if "jax_md" not in sys.modules:
        sys.modules["jax_md"] = _lazy_package()
    return importlib.import_module("jax_md.partition")
