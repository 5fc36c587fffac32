"""Particle state and traced parameters: registered dataclass pytrees.

``State`` holds everything that evolves; ``Params`` holds the floats a user may differentiate or
``vmap`` over. Neither carries code-path choices: those live in the static, hashable
:class:`mpsas_jax.config.Config`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["State", "Params", "params_for", "FLUID", "WALL", "DUMMY", "KIND_NAMES"]

#: ``State.kind`` of fluid particles (they move and carry the flow).
FLUID = 0
#: ``State.kind`` of wall particles: fixed, take part in the pressure solve.
WALL = 1
#: ``State.kind`` of dummy particles: fixed, only fill the number density near walls.
DUMMY = 2
KIND_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy"}


def _register(cls):
    fields = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=fields, meta_fields=[])


@_register
@dataclasses.dataclass(frozen=True)
class State:
    """Particle state (all arrays; ``N`` particles in ``d`` dimensions, SI or scene units).

    Attributes:
      position: ``(N, d)`` particle positions.
      velocity: ``(N, d)`` velocities.
      density: ``(N,)`` mass density ``rho``.
      pressure: ``(N,)`` thermodynamic pressure ``P`` (not the MPS-AS variable ``p = P/rho``).
      energy: ``(N,)`` specific internal energy ``e`` (gas scenes; zero for liquids).
      mass: ``(N,)`` particle mass.
      alpha: ``(N,)`` per-particle artificial-viscosity coefficient of the switch
        (``ArtificialViscosity(switch=...)``: Morris & Monaghan 1997 or Cullen & Dehnen 2010);
        unused otherwise.
      kind: ``(N,)`` int32, one of :data:`FLUID`, :data:`WALL`, :data:`DUMMY`.
      time: ``()`` simulated time.
    """

    position: Any
    velocity: Any
    density: Any
    pressure: Any
    energy: Any
    mass: Any
    alpha: Any
    kind: Any
    time: Any

    def replace(self, **changes) -> State:
        return dataclasses.replace(self, **changes)

    @property
    def num_particles(self) -> int:
        return self.position.shape[-2]

    @property
    def dim(self) -> int:
        return self.position.shape[-1]

    @property
    def is_fluid(self):
        return self.kind == FLUID

    def astype(self, dtype) -> State:
        """Cast every floating field to ``dtype`` (kind stays int32)."""
        cast = {
            f.name: jnp.asarray(getattr(self, f.name), dtype)
            for f in dataclasses.fields(self)
            if f.name != "kind"
        }
        return State(kind=jnp.asarray(self.kind, jnp.int32), **cast)


@jax.tree_util.register_pytree_node_class
class Params:
    """Traced physical and numerical parameters: floats a user may differentiate or ``vmap``.

    A scene's params are exactly the parameters its effects declare (``Effect.params``), so
    ``jax.grad(loss)(scene.params)`` returns those and nothing else. Each is read as an
    attribute (``params.gamma``) and changed with :meth:`replace`; asking for a name the scene's
    effects do not use is an error that lists the valid ones. Units are the scene's (SI for the
    liquid scenes). The names, by effect:

    * ``Gravity``: ``gravity``, the ``(d,)`` body acceleration ``g``;
    * ``Viscosity``: ``viscosity``, the kinematic viscosity ``nu``;
    * ``IdealGas``: ``gamma``, the ratio of specific heats (> 1);
    * ``Liquid``: ``sound_speed`` ``c`` of the compressibility term ``1/(rho c^2 dt^2)``,
      ``rest_density`` ``rho0``, and ``relaxation``, the weight ``gamma_r`` of the
      density-error source ``gamma_r (n - n0)/(n0 dt^2)`` (Tanaka & Masunaga 2010);
    * ``ArtificialViscosity``: ``av_alpha``, ``av_beta`` (Monaghan 1992), ``av_alpha_min``,
      ``av_decay`` (the switch's floor of ``alpha`` and decay constant, read by both switches).
      The defaults (0.90, 2.04, 0.065, 0.110) were tuned by gradient descent on Sod
      (``experiments/tune_artificial_viscosity.py``) and checked on a held-out shock tube
      (``docs/differentiability.md``);
    * ``ArtificialConductivity``: ``av_conductivity``, Price's (2008) ``alpha_u``;
    * ``HeatConduction``: ``conductivity`` ``kappa`` and ``heat_capacity`` ``c_v``
      (``T = e / c_v``);
    * ``Collisions``: ``restitution``, the coefficient of the anti-clustering model.

    ``Params(**values)`` builds a set from names and values; a :class:`~mpsas_jax.scenes.Scene`
    completes it with its effects' defaults and refuses names they do not use.
    """

    __slots__ = ("_values",)

    def __init__(self, **values):
        object.__setattr__(self, "_values", dict(sorted(values.items())))

    # pytree: the values, in name order; the names are static
    def tree_flatten(self):
        return tuple(self._values.values()), tuple(self._values)

    @classmethod
    def tree_unflatten(cls, names, leaves):
        out = object.__new__(cls)
        object.__setattr__(out, "_values", dict(zip(names, leaves)))
        return out

    def __getattr__(self, name):
        values = object.__getattribute__(self, "_values")
        if name in values:
            return values[name]
        if name.startswith("__"):
            raise AttributeError(name)
        raise AttributeError(
            f"these params have no {name!r}: the scene's effects do not use it; its parameters "
            f"are {list(values)}"
        )

    def __setattr__(self, name, value):
        raise AttributeError("Params is immutable; use params.replace(name=value)")

    def __reduce__(self):
        return (_rebuild_params, (tuple(self._values.items()),))

    def __repr__(self):
        inner = ", ".join(f"{k}={v!r}" for k, v in self._values.items())
        return f"Params({inner})"

    def __eq__(self, other):
        if not isinstance(other, Params) or self.names() != other.names():
            return NotImplemented
        return all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(self, other))

    __hash__ = None

    def __iter__(self):
        return iter(self._values.values())

    def __contains__(self, name):
        return name in self._values

    def items(self):
        return self._values.items()

    def names(self) -> list[str]:
        """The parameter names, in order."""
        return list(self._values)

    def replace(self, **changes) -> Params:
        """A copy with the named values changed (only names these params have)."""
        unknown = set(changes) - set(self._values)
        if unknown:
            raise ValueError(
                f"unknown parameter name(s) {sorted(unknown)}: the scene's effects do not use "
                f"them; valid names are {self.names()}"
            )
        return Params(**{**self._values, **changes})

    def astype(self, dtype) -> Params:
        """Every leaf as an array of ``dtype`` (NumPy dtypes stay on the host)."""
        host = isinstance(dtype, type) and issubclass(dtype, np.generic)
        conv = (lambda v: np.asarray(v, dtype)) if host else (lambda v: jnp.asarray(v, dtype))
        return Params(**{k: conv(v) for k, v in self._values.items()})

    def to_dict(self) -> dict:
        """Plain floats and lists (None for traced values), e.g. for JSON."""
        out = {}
        for k, v in self._values.items():
            out[k] = None if isinstance(v, jax.core.Tracer) else np.asarray(v).tolist()
        return out


def _rebuild_params(items):
    return Params(**dict(items))


def params_for(effects, given: Params | None = None, what: str = "the scene") -> Params:
    """The params of ``effects``: each effect's declared defaults (``Effect.params``), with the
    values in ``given``; a name in ``given`` that no effect declares is a ``ValueError``."""
    defaults: dict = {}
    for e in effects:
        for k, v in getattr(e, "params", {}).items():
            defaults.setdefault(k, np.asarray(v, np.float64))
    values = dict(given.items()) if given is not None else {}
    extra = sorted(set(values) - set(defaults))
    if extra:
        raise ValueError(
            f"parameter(s) {extra} are not used by the effects of {what} "
            f"({[type(e).__name__ for e in effects]}); their parameters are {sorted(defaults)}"
        )
    return Params(**{**defaults, **values})
