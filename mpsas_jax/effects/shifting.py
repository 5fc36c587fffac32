"""Particle shifting: the gas's particles relocated toward an arrangement that matches their
volumes, so that a contact rests at uniform pressure."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import jax.numpy as jnp

from .. import operators as ops
from .base import Effect

__all__ = ["ParticleShifting"]


@dataclasses.dataclass(frozen=True)
class ParticleShifting(Effect):
    """Shift each gas particle down the gradient of its neighbours' volumes where the pressure
    is smooth (after Xu, Stansby & Laurence 2009, J. Comput. Phys. 228, 6703; Lind et al. 2012,
    J. Comput. Phys. 231, 1499):

    ``delta x_i = -C c_i dt l0 f_i <grad 1>^s_i``, added to ``x^n + dt u^{n+1}``,

    with ``C`` the traced ``params.shift_coefficient``, ``c_i`` the sound speed and
    ``<grad 1>^s_i = sum_j (g_i + g_j)`` the gas's symmetric gradient of the constant 1 (its
    volume-weighted pair vectors with the central scales: the MPS form of Lind's concentration
    gradient ``sum_j V_j grad W_ij``).

    Why: a uniform pressure ``P`` pushes particle ``i`` with ``-(P/rho_i) <grad 1>^s_i``, which
    vanishes only where the particles sit as their carried volumes say (on a lattice, not across
    a volume jump). Without the shift, at a contact, where the volume jumps five-fold in Sod's
    problem, the gas rests in a balance with a pressure jump: a blip of 14% of ``p*`` that no
    later step removes. The shift moves the particles until ``<grad 1>^s`` vanishes, and the pressure force
    then evens the pressure out.

    The particles keep their mass, velocity, density and energy, so mass, momentum and energy
    are conserved exactly; the shift moves gas relative to its flow by ``C c dt |<grad 1>^s|
    l0`` per step (at most about 0.01 l0 at Sod's contact, where ``l0 |<grad 1>^s|`` is 0.08
    before the shift settles it).

    ``f_i = clip(1 - (P_max/P_min - 1)/pressure_span, 0, 1)`` over the particle and its gas
    kernel's neighbours turns the shift off across shocks (Sod's pressure jumps 3-fold,
    a blast's by orders of magnitude), where the volumes lag the compression by design.

    Attributes:
      pressure_span: the relative pressure span within the kernel, ``P_max/P_min - 1``, at and
        above which no shift acts (> 0; default 1: off where the pressure doubles within the
        kernel, full where it is uniform).
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({"shift_coefficient": 0.5})

    pressure_span: float = 1.0

    def __post_init__(self):
        span = self.pressure_span
        if isinstance(span, bool) or not (isinstance(span, (int, float)) and span > 0):
            raise ValueError(
                f"ParticleShifting's pressure_span is a relative pressure span > 0 (e.g. 1.0: "
                f"off where the pressure doubles within the kernel), got {span!r}"
            )

    def validate(self, config):
        if not config.material.volume_weighted:
            raise ValueError(
                f"ParticleShifting relocates particles toward their carried volumes, which "
                f"only a volume-weighted material has (IdealGas); this scene's material is "
                f"{type(config.material).__name__}: leave ParticleShifting out"
            )

    def displacement(self, ctx):
        ones = jnp.ones_like(ctx.rho)
        grad_one = ctx.geometry.symmetric_gradient(ones)
        factor = self.smooth_pressure(ctx)
        rate = ctx.params.shift_coefficient * ctx.sound_speed * ctx.config.l0 * ctx.dt
        return jnp.where(ctx.moving[:, None], -(rate * factor)[:, None] * grad_one, 0.0)

    def smooth_pressure(self, ctx):
        """``f_i = clip(1 - (P_max/P_min - 1)/pressure_span, 0, 1)`` ``(N,)`` over ``i`` and
        the neighbours within its gas kernel (1 where the pressure is uniform)."""
        high, low = ops.neighbourhood_range(ctx.pairs, ctx.w_v > 0, ctx.rho * ctx.p)
        pos = low > 0  # no pressure within the kernel: no shift (a double where, for AD)
        span = jnp.where(pos, high / jnp.where(pos, low, 1.0) - 1.0, jnp.inf)
        return jnp.clip(1.0 - span / self.pressure_span, 0.0, 1.0)
