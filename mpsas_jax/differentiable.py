"""Runs under ``jax.grad``, ``jax.vmap`` and ``jax.jit``: the pure fixed-length rollout.

The host driver (:func:`mpsas_jax.simulate`) checks the neighbour list, NaNs and escaped
particles between compiled chunks, which needs concrete values. When it is handed *traced*
parameters (inside ``jax.grad``, ``jax.vmap`` or ``jax.jit``) it calls :func:`rollout` instead:

1. :func:`plan` runs the host driver once at the scene's own parameters (cached per scene, end
   time and dtype) to learn the number of steps and the neighbour capacity the run needs;
2. :func:`rollout` allocates the neighbour list on the host with a margin on that capacity, then
   runs one ``lax.scan`` of a fixed number of steps (``jax.checkpoint`` on every step, so
   reverse-mode memory grows only by one carried state per step). Steps after ``t_end`` leave
   the state unchanged, so a margin on the step count costs only idle steps;
3. the result is never silently wrong: if the list overflowed, a fluid particle escaped, a
   pressure solve did not converge, or the scan ended before ``t_end``, every float of the
   returned state is NaN (and ``ok`` is False); an adjoint solve of the backward pass that does
   not converge makes the gradient NaN.

Gradients are the derivative of the run: the step size is differentiated through its formula
(CFL, force and diffusion limits, and the split of the last steps that lands on ``t_end``) at
the step count the plan fixed (:func:`mpsas_jax.step.stable_dt`; ``Config.freeze_dt`` stops
it), the pressure solve is differentiated implicitly through CG's adjoint
(``lax.custom_linear_solve``), and no gradient flows through the neighbour list (its indices
are piecewise constant in the positions).
"""

from __future__ import annotations

from .checks import is_traced
from .rollout import Plan, cg_converged, rollout
from .simulate import plan

__all__ = ["Plan", "plan", "rollout", "is_traced", "cg_converged"]
