"""The effect and material interfaces: the hooks the step calls."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

from .. import operators as ops

__all__ = ["Effect", "Material"]


class Effect:
    """Base class of all physics terms (subclasses are frozen dataclasses).

    ``params`` (a class attribute) declares the effect's traced parameters and their defaults,
    ``{name: value}``; a scene's :class:`~mpsas_jax.state.Params` are the union over its
    effects, and a hook reads them as ``ctx.params.<name>``.
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({})

    def prepare(self, ctx):
        """Pair arrays the effect's later hooks share, computed once a step after the material
        stage (read back as ``ctx.prepared[self]``; None: nothing)."""
        return None

    def acceleration(self, ctx):
        return None

    def uniform_acceleration(self, ctx):
        """The part of the acceleration that is the same everywhere (a body force, ``(d,)``;
        None: none), which boundary rows carry into the walls."""
        return None

    def heating(self, ctx):
        return None

    def pressure_source(self, ctx):
        return None

    def dirichlet(self, ctx):
        return None

    def diagonal(self, ctx):
        """An extra diagonal ``(N,) >= 0`` of the pressure operator (a Robin boundary term;
        None: none). It enters the operator only, not the ``kappa p*`` of the right-hand
        side."""
        return None

    def number_density_reference(self, ctx):
        """The rest number density ``(N,)`` the liquid's density-error source measures against
        (None: the lattice's ``n0``)."""
        return None

    def couplings(self, ctx, coupling, solid, dirichlet):
        """The pressure equation's pair couplings ``(N, K)`` and the rows that take part
        (``solid``, ``(N,)``), changed by a boundary rule."""
        return coupling, solid

    def source_divergence(self, ctx, u):
        """The pressure equation's ``div u*`` if a boundary rule sets it (None: the
        material's)."""
        return None

    def boundary_rows(self, ctx, coupling, kappa, p_star):
        """``(rows, rhs)``: rows ``(N,)`` bool of the pressure equation whose right-hand side a
        boundary rule replaces by ``rhs`` (None: none)."""
        return None

    def after_solve(self, ctx, p_new, active, dirichlet):
        """The solved pressure, changed by a boundary rule before the correction."""
        return p_new

    def after_correction(self, ctx, u):
        return u

    def displacement(self, ctx):
        """A displacement ``(N, d)`` of the particles over this step that their velocity does
        not carry (particle shifting; None: none). The step adds it to
        ``x^n + dt u^{n+1}``; the particles keep their mass, velocity, density and energy."""
        return None

    def update_state(self, ctx, new):
        """Advance state fields the effect owns (e.g. the switch's ``alpha``)."""
        return new

    def validate(self, config):
        """Raise ``ValueError`` if the effect cannot work with ``config`` (its material, its
        dimension); called when the :class:`~mpsas_jax.config.Config` is built."""
        return None

    def max_dt(self, config, state, params):
        """An upper bound on the step this effect needs (None: no limit)."""
        return None


class Material(Effect):
    """The equation of state and the compressibility term of the pressure equation."""

    #: use the minimum-pressure (stabilised) gradient for the projection
    stabilised_gradient: bool = False
    #: operators carry the per-particle volume factor ``V_j / l0^d`` (``ctx.w_v``)
    volume_weighted: bool = False
    #: gradient and divergence corrected by the moment matrix (``ctx.scale``)
    corrected: bool = False
    #: largest kernel radius the material may use, in ``l0`` (enters the neighbour cutoff)
    cutoff_radius: float = 0.0
    #: the pressure system is Laplacian-like (small compressibility diagonal), so that a large
    #: one pays for multigrid (``multigrid.Automatic``); False keeps Jacobi at every size
    multigrid_pays: ClassVar[bool] = True

    def geometry(self, ctx, include=None):
        """The :class:`~mpsas_jax.operators.PairGeometry` of the material's gradient and
        divergence (``ctx.geometry``): the density-radius weights ``w_g`` over ``n0``;
        ``include`` ``(N,)`` further weights each neighbour."""
        w = ctx.w_g if include is None else ctx.w_g * ctx.pairs.gather(include)
        return ops.PairGeometry.of(ctx.pairs, w, ctx.config.n0)

    def divergence(self, ctx, u):
        """The divergence of the pressure equation's source ``div u* / dt``."""
        return ctx.geometry.divergence(u)

    def correct(self, ctx, u_star, p_new):
        """Projection ``u^{n+1} = u* - dt <grad p^{n+1}>`` (moving particles)."""
        grad_p = ctx.geometry.gradient(p_new, stabilise=self.stabilised_gradient)
        return u_star - ctx.dt * grad_p

    def limited_acceleration(self, ctx, a):
        """The acceleration the force criterion ``dt <= force_cfl sqrt(l0/|a|)`` bounds."""
        return a

    def finish(self, ctx, p_new, heat):
        """``(rho, P, e)`` at the end of the step (``ctx.u_new``, ``ctx.u_mid`` and
        ``ctx.div_u_new`` hold the corrected velocity)."""
        raise NotImplementedError
