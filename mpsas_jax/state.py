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

__all__ = ["State", "Params", "FLUID", "WALL", "DUMMY", "KIND_NAMES"]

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
      alpha: ``(N,)`` per-particle artificial-viscosity coefficient of the Morris & Monaghan
        (1997) switch (``ArtificialViscosity(switch=True)``); unused otherwise.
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


@_register
@dataclasses.dataclass(frozen=True)
class Params:
    """Traced physical and numerical parameters (floats; differentiable and ``vmap``-able).

    Only the fields that the scene's effects use enter the compiled step; the rest are carried
    along untouched. Units are the scene's (SI for the liquid scenes).

    Attributes:
      gravity: ``(d,)`` body acceleration ``g``.
      viscosity: kinematic viscosity ``nu``.
      gamma: ratio of specific heats of the ideal gas (> 1).
      sound_speed: liquid sound speed ``c`` in the compressibility term ``1/(rho c^2 dt^2)``.
      rest_density: liquid density ``rho0``.
      relaxation: weight ``gamma_r`` of the density-error source ``gamma_r (n - n0)/(n0 dt^2)``
        (Tanaka & Masunaga 2010), liquids only.
      av_alpha, av_beta: Monaghan (1992) artificial-viscosity coefficients.
      av_alpha_min, av_decay: Morris & Monaghan (1997) switch: floor of ``alpha`` and decay constant.
        The defaults (0.90, 2.04, 0.065, 0.110) were tuned by gradient descent on Sod
        (``experiments/tune_artificial_viscosity.py``, from Monaghan's 1, 2 and Morris &
        Monaghan's 0.1, 0.2) and checked on a held-out shock tube (README, gradients).
      av_conductivity: Price (2008) artificial-conductivity coefficient ``alpha_u``.
      conductivity: heat conductivity ``kappa`` (for ``HeatConduction``).
      heat_capacity: ``c_v`` of the gas (for ``HeatConduction``; ``T = e / c_v``).
      restitution: coefficient of the collision (anti-clustering) model.
    """

    gravity: Any = (0.0, -9.81)
    viscosity: Any = 0.0
    gamma: Any = 1.4
    sound_speed: Any = 1500.0
    rest_density: Any = 1000.0
    relaxation: Any = 0.05
    av_alpha: Any = 0.90
    av_beta: Any = 2.04
    av_alpha_min: Any = 0.065
    av_decay: Any = 0.110
    av_conductivity: Any = 1.0
    conductivity: Any = 0.0
    heat_capacity: Any = 1.0
    restitution: Any = 0.2

    def replace(self, **changes) -> Params:
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(
                f"unknown parameter name(s) {sorted(unknown)}; valid names are {Params.names()}"
            )
        return dataclasses.replace(self, **changes)

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    def astype(self, dtype) -> Params:
        """Every leaf as an array of ``dtype`` (NumPy dtypes stay on the host)."""
        host = isinstance(dtype, type) and issubclass(dtype, np.generic)
        conv = (lambda v: np.asarray(v, dtype)) if host else (lambda v: jnp.asarray(v, dtype))
        return Params(**{f.name: conv(getattr(self, f.name)) for f in dataclasses.fields(self)})

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            v = v if isinstance(v, jax.core.Tracer) else np.asarray(v)
            out[f.name] = None if isinstance(v, jax.core.Tracer) else v.tolist()
        return out
