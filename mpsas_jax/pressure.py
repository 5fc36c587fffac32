"""The matrix-free all-speed pressure equation and its CG solve.

Arai & Koshizuka's MPS-AS correction, ``u^{n+1} = u* - dt grad p^{n+1}`` with the pressure
equation closing it, gives for the MPS-AS variable ``p = P/rho``

    (lap - kappa) p^{n+1} = div u* / dt - kappa p*  [- the effects' sources: a liquid's density error],

with ``kappa = 1/(dt^2 c_imp^2)``: ``c_imp^2 = (gamma-1) p*`` for an ideal gas (the seed's
Helmholtz equation) and ``c_imp^2 = c^2`` for a liquid; ``c -> inf`` gives MPS's incompressible
pressure Poisson equation. Written as ``A x = b`` with

    (A x)_i = sum_j c_ij (x_i - x_j) + kappa_i x_i,   c_ij = (2d/(lambda n0)) w_ij f_i f_j

(``f`` the per-particle include factor) the operator is symmetric by construction, and positive
definite whenever some ``kappa_i > 0`` or some particle is held at the Dirichlet value ``p = 0``
(free surface). Dirichlet and excluded rows are identity rows with ``b_i = 0``. It is solved with
a Jacobi-preconditioned conjugate-gradient loop with a warm start, wrapped in
``lax.custom_linear_solve`` so that its derivative is an implicit (adjoint) solve, as in
``jax.scipy.sparse.linalg.cg``; unlike that routine it also reports the iteration count, and
:func:`solve` returns the true relative residual ``|b - Ax|/|b|``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .neighbors import slot_sum

__all__ = ["PressureSystem", "solve", "pcg", "assemble_dense"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PressureSystem:
    """``A x = b`` in matrix-free form (all arrays; ``N`` rows, ``K`` neighbour slots).

    Attributes:
      j: ``(N, K)`` neighbour indices.
      coupling: ``(N, K)`` off-diagonal weights ``c_ij >= 0`` (symmetric: ``c_ij = c_ji``).
      kappa: ``(N,)`` compressibility diagonal ``>= 0``.
      active: ``(N,)`` 1 for unknowns, 0 for Dirichlet (``p = 0``) or excluded rows.
      rhs: ``(N,)`` right-hand side (zero on inactive rows).
    """

    j: Any
    coupling: Any
    kappa: Any
    active: Any
    rhs: Any

    def matvec(self, x):
        xa = x * self.active
        csum = slot_sum(self.coupling)
        off = slot_sum(self.coupling * xa[self.j])
        ax = csum * x - off + self.kappa * x
        return self.active * ax + (1.0 - self.active) * x

    def diagonal(self):
        d = slot_sum(self.coupling) + self.kappa
        return self.active * d + (1.0 - self.active)


def _pcg_loop(matvec, b, *, tol, atol, maxiter, precond):
    """Preconditioned CG (Hestenes & Stiefel 1952) from ``x = 0``; stops when ``|r| <=
    max(tol |b|, atol)`` or after ``maxiter`` iterations. Returns ``(x, iterations)``."""
    bs = jnp.vdot(b, b)
    stop2 = jnp.maximum(tol**2 * bs, atol**2)
    z0 = precond(b)
    carry = (jnp.zeros_like(b), b, z0, jnp.vdot(b, z0), jnp.asarray(0, jnp.int32))

    def cond(c):
        _, r, _, _, k = c
        return (jnp.vdot(r, r) > stop2) & (k < maxiter)

    def body(c):
        x, r, p, gamma, k = c
        ap = matvec(p)
        alpha = gamma / jnp.vdot(p, ap)
        x = x + alpha * p
        r = r - alpha * ap
        z = precond(r)
        gamma_new = jnp.vdot(r, z)
        p = z + (gamma_new / gamma) * p
        return x, r, p, gamma_new, k + 1

    x, *_, k = jax.lax.while_loop(cond, body, carry)
    return x, k


def pcg(matvec, b, x0, *, tol: float, atol: float, maxiter: int, precond, check=None):
    """Solve the symmetric positive-definite system ``matvec(x) = b`` by preconditioned CG.

    Stops when ``|b - A x| <= max(tol |b|, atol)``. Returns ``(x, iterations)``.

    The warm start enters as a correction: ``x = x0 + d`` with ``A d = b - A x0``, and ``d`` is
    solved from 0 inside ``lax.custom_linear_solve`` (``symmetric=True``). The derivative is then
    exactly the implicit one, ``A dx = db - dA x`` (``dx = A^-1 (db - dA x0) - A^-1 dA d``), and
    the tangent and adjoint solves that differentiation adds also start from 0, not from the
    primal warm start, which is no guess at all for them. ``x0`` and the preconditioner carry
    no derivative. ``iterations`` is an integer diagnostic (of the primal solve).

    With ``check`` (a factor, as ``Config.cg_check``) every solve, the primal one and the
    tangent and adjoint ones that differentiation adds, returns NaN if its residual ends above
    ``check`` times its stopping threshold, or above the threshold itself when it stopped at
    ``maxiter``: a traced run then never returns a value, or a gradient, from an unconverged
    solve.
    """
    x0 = jax.lax.stop_gradient(x0)
    r0 = b - matvec(x0)
    # the primal criterion |r| <= tol |b| as a relative tolerance on r0; the same number then
    # serves the tangent/adjoint solves, never looser than tol
    bn, rn = jax.lax.stop_gradient((jnp.linalg.norm(b), jnp.linalg.norm(r0)))
    rel = tol * bn / jnp.where(rn > 0, rn, 1.0)

    def loop(tol_):
        def run(mv, rhs):
            x, k = _pcg_loop(mv, rhs, tol=tol_, atol=atol, maxiter=maxiter, precond=precond)
            if check is not None:
                r = rhs - mv(x)
                rr, stop = jnp.vdot(r, r), jnp.maximum(tol_**2 * jnp.vdot(rhs, rhs), atol**2)
                ok = (rr <= check**2 * stop) & ((k < maxiter) | (rr <= stop))
                x = x * jnp.where(ok, 1.0, jnp.nan).astype(x.dtype)
            return x, k

        return run

    d, iterations = jax.lax.custom_linear_solve(
        matvec, r0, solve=loop(rel), transpose_solve=loop(tol), symmetric=True, has_aux=True
    )
    return x0 + d, iterations


def solve(system: PressureSystem, x0, *, tol: float, maxiter: int, check=None, precond=None):
    """Preconditioned CG from the warm start ``x0`` (``precond``: a function ``r -> z``, such
    as :meth:`mpsas_jax.multigrid.Multigrid.build` gives; None: Jacobi).

    Returns ``(x, residual, iterations)`` with ``residual = |b - A x| / |b|`` (0 when
    ``b = 0``). The derivative of ``x`` is an implicit (adjoint) CG solve, accurate only when
    both solves converge; with ``check`` (see :func:`pcg`) an unconverged solve, forward or
    adjoint, gives NaN instead.
    """
    if precond is None:
        inv_diag = 1.0 / system.diagonal()

        def precond(r):
            return inv_diag * r

    x0 = x0 * system.active
    x, iterations = pcg(
        system.matvec,
        system.rhs,
        x0,
        tol=tol,
        # a floor far below any primal threshold: the tangent and adjoint solves reuse this
        # routine, and a zero right-hand side with atol = 0 would iterate into 0/0
        atol=float(np.finfo(system.rhs.dtype).tiny ** 0.25),
        maxiter=maxiter,
        precond=precond,
        check=check,
    )
    # a diagnostic only: computed on stopped values, so that no tangent of |r| (undefined at
    # r = 0) is ever formed
    sys_c, x_c = jax.lax.stop_gradient((system, x))
    res = sys_c.rhs - sys_c.matvec(x_c)
    bnorm = jnp.linalg.norm(sys_c.rhs)
    rnorm = jnp.linalg.norm(res)
    residual = jnp.where(bnorm > 0, rnorm / jnp.where(bnorm > 0, bnorm, 1.0), rnorm)
    return x, residual, jax.lax.stop_gradient(iterations)


def assemble_dense(system: PressureSystem):
    """The dense ``(N, N)`` matrix of ``system.matvec`` (for tests on small clouds)."""
    n = system.rhs.shape[0]
    eye = jnp.eye(n, dtype=system.rhs.dtype)
    return jax.vmap(system.matvec, in_axes=1, out_axes=1)(eye)
