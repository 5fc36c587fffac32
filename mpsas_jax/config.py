"""Static, hashable configuration: it picks code paths and sizes, never carries traced values.

Changing any field of :class:`Config` recompiles the step. Physical values that a user may
differentiate or ``vmap`` over belong in :class:`mpsas_jax.state.Params` instead.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .kernel import lattice_constants
from .multigrid import Automatic

__all__ = ["Config"]


@dataclasses.dataclass(frozen=True)
class Config:
    """Numerical configuration of a scene.

    Attributes:
      dim: spatial dimension (2 or 3).
      l0: initial particle spacing.
      effects: the physics terms the step is composed of (see :mod:`mpsas_jax.effects`);
        exactly one material (``IdealGas`` or ``Liquid``).
      re_density: kernel radius for number density and gradient, in units of ``l0``.
      re_laplacian: kernel radius for the Laplacian (viscosity, pressure equation), in ``l0``.
      cfl: Courant number: ``dt <= cfl * l0 / max(|u| + c_explicit)``.
      force_cfl: force criterion ``dt <= force_cfl sqrt(l0 / max|a|)`` applied inside the step
        (0 disables it); the step may then be shorter than the rollout planned.
      dt_max: upper bound on the step (scene units); ``dt`` a fixed step if ``fixed_dt``.
      fixed_dt: use ``dt_max`` for every step (the last one is shortened to hit ``t_end``).
      freeze_dt: stop the derivative of the step size (CFL, force and diffusion limits, and
        the split of the last steps). Off by default, so that ``jax.grad`` of an adaptive run
        is the derivative of that run; on, it is the derivative of the scheme at the run's
        step sizes held fixed (cheaper to reason about, not the run's derivative).
      viscous_number: ``dt <= viscous_number * l0^2 / nu`` when viscosity is on.
      cg_tol: relative residual at which CG stops: one number for every dtype, or a pair
        ``(float64, float32)`` (None: ``(1e-8, 1e-5)``). ``scenes.dam_break`` sets
        ``(1e-6, 1e-5)``: its front is the same as at 1e-8 within the measure's jitter, at
        18-24% fewer iterations (``docs/performance.md``).
      cg_maxiter: CG iteration cap; a solve that ends above ``cg_check * cg_tol`` is reported.
      cg_check: factor on ``cg_tol`` above which a solve counts as not converged.
      preconditioner: CG's preconditioner, built every step from the pressure system
        (:mod:`mpsas_jax.multigrid`): :class:`~mpsas_jax.multigrid.Jacobi`,
        :class:`~mpsas_jax.multigrid.Multigrid`, or :class:`~mpsas_jax.multigrid.Automatic`
        (default: multigrid above 8,000 particles of liquid, where it is faster; Jacobi for a
        gas at every size; ``docs/performance.md``).
      skin: Verlet skin of the neighbour list, in ``l0``.
      hexagonal: the scene starts on the close-packed lattice (hexagonal in 2D, face-centred
        cubic in 3D), so ``n0``, ``lambda`` and the free-surface neighbour count are measured on
        that lattice (:func:`mpsas_jax.kernel.lattice_constants`); ``l0`` is the side of the
        square (cube) of the same particle volume: ``sqrt(dx dy)`` in 2D.
      capacity_multiplier: spare neighbour-buffer capacity at allocation.
      chunk_steps: steps per compiled chunk between host checks (overflow, NaN, progress).
      min_spacing: at the start of a run, two particles closer than ``min_spacing * l0`` are
        reported as overlapping (``ValueError``); duplicates are the zero-distance case.
      checkpoint: wrap every step of the scan in ``jax.checkpoint``, so that reverse-mode
        memory holds one carried state per step instead of every intermediate of every step.
    """

    dim: int
    l0: float
    effects: tuple = ()
    re_density: float = 2.1
    re_laplacian: float = 3.1
    cfl: float = 0.2
    force_cfl: float = 0.25
    dt_max: float = 1e-3
    fixed_dt: bool = False
    freeze_dt: bool = False
    viscous_number: float = 0.1
    cg_tol: float | None = None
    cg_maxiter: int = 2000
    cg_check: float = 10.0
    preconditioner: Any = Automatic()
    skin: float = 0.3
    hexagonal: bool = False
    capacity_multiplier: float = 1.3
    chunk_steps: int = 50
    min_spacing: float = 0.25
    checkpoint: bool = True

    def __post_init__(self):
        # plain Python numbers: a NumPy float64 scalar here is not "weakly typed", so it would
        # promote a float32 run's time step (and everything downstream) to float64
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.floating):
                object.__setattr__(self, f.name, float(v))
            elif isinstance(v, np.integer):
                object.__setattr__(self, f.name, int(v))
        if self.dim not in (2, 3):
            raise ValueError(f"Config.dim must be 2 or 3, got {self.dim}")
        tols = self.cg_tol if isinstance(self.cg_tol, (tuple, list)) else (self.cg_tol,)
        positive = all(
            isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and v > 0
            for v in tols
        )
        pair = isinstance(self.cg_tol, (tuple, list))
        if self.cg_tol is not None and not (positive and (len(tols) == 2 or not pair)):
            raise ValueError(
                "Config.cg_tol must be a number > 0, a pair (float64, float32) of them, or None,"
                f" got {self.cg_tol!r}"
            )
        if pair:
            object.__setattr__(self, "cg_tol", tuple(float(v) for v in self.cg_tol))
        for name in ("l0", "re_density", "re_laplacian", "cfl", "dt_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"Config.{name} must be a number > 0, got {v!r}")
        if self.skin < 0:
            raise ValueError(f"Config.skin must be >= 0, got {self.skin}")
        if int(self.cg_maxiter) < 1 or int(self.chunk_steps) < 1:
            raise ValueError("Config.cg_maxiter and Config.chunk_steps must be >= 1")
        from .effects import Effect, Material

        for e in self.effects:
            if not isinstance(e, Effect):
                raise ValueError(
                    f"Config.effects must hold Effect objects (e.g. mpsas_jax.effects.Gravity()),"
                    f" got {e!r}"
                )
        materials = [e for e in self.effects if isinstance(e, Material)]
        if len(materials) != 1:
            raise ValueError(
                "Config.effects must contain exactly one material (mpsas_jax.effects.IdealGas()"
                f" or mpsas_jax.effects.Liquid()), got {len(materials)}: {materials}"
            )
        names = [type(e).__name__ for e in self.effects]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"Config.effects lists {dup} more than once")
        for e in self.effects:
            e.validate(self)

    @property
    def pressure_preconditioner(self):
        """The preconditioner the step builds: ``preconditioner``, resolved for the material
        where it offers ``for_material`` (:class:`~mpsas_jax.multigrid.Automatic` keeps
        Jacobi for a gas at every size)."""
        choose = getattr(self.preconditioner, "for_material", None)
        return self.preconditioner if choose is None else choose(self.material)

    def tolerance(self, dtype) -> float:
        """CG relative tolerance for a run in ``dtype`` (``cg_tol``'s entry for it)."""
        import numpy as np

        tol = (1e-8, 1e-5) if self.cg_tol is None else self.cg_tol
        if not isinstance(tol, tuple):
            return float(tol)
        return tol[0] if np.dtype(dtype).itemsize >= 8 else tol[1]

    def replace(self, **changes) -> Config:
        return dataclasses.replace(self, **changes)

    @property
    def material(self):
        from .effects import Material

        return next(e for e in self.effects if isinstance(e, Material))

    def has(self, effect_type) -> bool:
        return any(isinstance(e, effect_type) for e in self.effects)

    def get(self, effect_type):
        return next((e for e in self.effects if isinstance(e, effect_type)), None)

    # Lattice constants (host floats; they depend only on static fields).
    @property
    def n0(self) -> float:
        return lattice_constants(self.dim, self.re_density, self.hexagonal)[0]

    @property
    def n0_laplacian(self) -> float:
        return lattice_constants(self.dim, self.re_laplacian, self.hexagonal)[0]

    @property
    def lam(self) -> float:
        return lattice_constants(self.dim, self.re_laplacian, self.hexagonal)[1] * self.l0**2

    @property
    def cutoff(self) -> float:
        return max(self.re_density, self.re_laplacian, self.material.cutoff_radius) * self.l0

    @property
    def effect_names(self) -> list[str]:
        return [type(e).__name__ for e in self.effects]
