"""Physics terms a scene is composed of.

Each effect is a frozen (hashable) dataclass; its fields are *static* options, and the values a
user may differentiate come from :class:`mpsas_jax.state.Params`. The step
(:mod:`mpsas_jax.step`) calls the hooks of exactly the effects in ``Config.effects``, so the code
of an absent effect is never traced. Hooks that an effect does not override contribute nothing.

Hooks (``ctx`` is the per-step :class:`mpsas_jax.step.Context`):

* ``acceleration(ctx)``: explicit term of the prediction ``u* = u^n + dt a``, ``(N, d)``.
* ``heating(ctx)``: specific heating rate ``de/dt`` (gas), ``(N,)``, evaluated after the
  correction (``ctx.u_mid`` is the mid-step velocity, so pairwise work terms conserve energy).
* ``pressure_source(ctx)``: extra right-hand side of the pressure equation, ``(N,)``.
* ``dirichlet(ctx)``: particles held at ``p = 0`` (free surface), ``(N,)`` bool.
* ``diagonal(ctx)``: an extra diagonal of the pressure operator (a Robin term), ``(N,)``.
* ``number_density_reference(ctx)``: the rest number density the liquid's density-error
  source measures against, ``(N,)``.
* ``after_correction(ctx, u)``: velocity fix after the projection (collisions, pair
  damping), ``(N, d)``.
* ``displacement(ctx)``: a shift of the particles that their velocity does not carry
  (particle shifting), ``(N, d)``, added to ``x^n + dt u^{n+1}``.
* ``update_state(ctx, new)``: advance fields the effect owns (the switch's ``alpha``).
* ``validate(config)``: refuse a configuration the effect cannot work in (called by
  ``Config``).
* ``max_dt(config, state, params)``: a step bound the effect needs (explicit diffusion).

Materials (exactly one per scene) also give the density, the MPS-AS pressure variable
``p = P/rho``, the compressibility diagonal ``kappa`` and the explicit signal speed for the CFL
limit.
"""

from .base import Effect as Effect
from .base import Material as Material
from .boundaries import Collisions as Collisions
from .boundaries import FreeSurface as FreeSurface
from .boundaries import Walls as Walls
from .damping import PairDamping as PairDamping
from .forces import ArtificialViscosity as ArtificialViscosity
from .forces import Gravity as Gravity
from .forces import Viscosity as Viscosity
from .friction import WallFriction as WallFriction
from .heat import ArtificialConductivity as ArtificialConductivity
from .heat import HeatConduction as HeatConduction
from .materials import IdealGas as IdealGas
from .materials import Liquid as Liquid
from .shifting import ParticleShifting as ParticleShifting
from .surface import ExtrapolatedSurface as ExtrapolatedSurface
from .switches import CullenDehnen as CullenDehnen
from .switches import MorrisMonaghan as MorrisMonaghan

__all__ = [
    "Effect",
    "Material",
    "IdealGas",
    "Liquid",
    "Gravity",
    "Viscosity",
    "WallFriction",
    "ArtificialViscosity",
    "ArtificialConductivity",
    "HeatConduction",
    "FreeSurface",
    "ExtrapolatedSurface",
    "Walls",
    "Collisions",
    "PairDamping",
    "ParticleShifting",
    "MorrisMonaghan",
    "CullenDehnen",
    "available_effects",
]


def available_effects() -> dict:
    """Name -> class of every effect a scene may list."""
    return {
        c.__name__: c
        for c in (
            IdealGas,
            Liquid,
            Gravity,
            Viscosity,
            WallFriction,
            ArtificialViscosity,
            ArtificialConductivity,
            HeatConduction,
            FreeSurface,
            ExtrapolatedSurface,
            Walls,
            Collisions,
            PairDamping,
            ParticleShifting,
        )
    }
