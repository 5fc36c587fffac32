"""The matrix-free all-speed pressure equation and its CG solve.

Arai & Koshizuka's MPS-AS correction, ``u^{n+1} = u* - dt grad p^{n+1}`` with the pressure
equation closing it, gives for the MPS-AS variable ``p = P/rho``

    (lap - kappa) p^{n+1} = div u* / dt - kappa p*  [- gamma_r (n - n0)/(n0 dt^2) for liquids],

with ``kappa = 1/(dt^2 c_imp^2)``: ``c_imp^2 = (gamma-1) p*`` for an ideal gas (the seed's
Helmholtz equation) and ``c_imp^2 = c^2`` for a liquid; ``c -> inf`` gives MPS's incompressible
pressure Poisson equation. Written as ``A x = b`` with

    (A x)_i = sum_j c_ij (x_i - x_j) + kappa_i x_i,   c_ij = (2d/(lambda n0)) w_ij f_i f_j

(``f`` the per-particle include factor) the operator is symmetric by construction, and positive
definite whenever some ``kappa_i > 0`` or some particle is held at the Dirichlet value ``p = 0``
(free surface). Dirichlet and excluded rows are identity rows with ``b_i = 0``. It is solved with
``jax.scipy.sparse.linalg.cg`` with a Jacobi preconditioner and a warm start; since that routine
reports no convergence flag, :func:`solve` returns the true relative residual ``|b - Ax|/|b|``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.sparse.linalg import cg

__all__ = ["PressureSystem", "solve", "assemble_dense"]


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
        csum = jnp.sum(self.coupling, axis=-1)
        off = jnp.sum(self.coupling * xa[self.j], axis=-1)
        ax = csum * x - off + self.kappa * x
        return self.active * ax + (1.0 - self.active) * x

    def diagonal(self):
        d = jnp.sum(self.coupling, axis=-1) + self.kappa
        return self.active * d + (1.0 - self.active)


def solve(system: PressureSystem, x0, *, tol: float, maxiter: int):
    """Jacobi-preconditioned CG from the warm start ``x0``.

    Returns ``(x, residual)`` with ``residual = |b - A x| / |b|`` (0 when ``b = 0``). The
    derivative of ``x`` is an implicit (adjoint) CG solve (``lax.custom_linear_solve`` inside
    ``jax.scipy.sparse.linalg.cg``), accurate only when both solves converge.
    """
    inv_diag = 1.0 / system.diagonal()
    x0 = x0 * system.active
    x, _ = cg(
        system.matvec,
        system.rhs,
        x0=x0,
        tol=tol,
        # a floor far below any primal threshold: the tangent and adjoint solves reuse this
        # routine, and a zero right-hand side with atol = 0 would iterate into 0/0
        atol=float(np.finfo(system.rhs.dtype).tiny ** 0.25),
        maxiter=maxiter,
        M=lambda r: inv_diag * r,
    )
    # a diagnostic only: computed on stopped values, so that no tangent of |r| (undefined at
    # r = 0) is ever formed
    sys_c, x_c = jax.lax.stop_gradient((system, x))
    res = sys_c.rhs - sys_c.matvec(x_c)
    bnorm = jnp.linalg.norm(sys_c.rhs)
    rnorm = jnp.linalg.norm(res)
    residual = jnp.where(bnorm > 0, rnorm / jnp.where(bnorm > 0, bnorm, 1.0), rnorm)
    return x, residual


def assemble_dense(system: PressureSystem):
    """The dense ``(N, N)`` matrix of ``system.matvec`` (for tests on small clouds)."""
    n = system.rhs.shape[0]
    eye = jnp.eye(n, dtype=system.rhs.dtype)
    return jax.vmap(system.matvec, in_axes=1, out_axes=1)(eye)
