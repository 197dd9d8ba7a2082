"""Pressure projection enforcing ∂ε/∂t + ∇·(ε u) = 0.

With φ = p Δt / ρ the corrected velocity u = u* − ∇φ satisfies the discrete
continuity equation when ``∇·(ε ∇φ) = ∇·(ε u*) + (ε^{n+1} − ε^n)/Δt``.

* ε ≡ 1 (``config.variable_eps = False``): constant-coefficient Poisson
  problem, solved directly by fast diagonalisation on the 1-D Laplacians that
  jax-cfd's ``array_utils.laplacian_matrix_w_boundaries`` builds for our
  pressure BCs (Neumann at walls, Dirichlet at outlets, periodic), with the
  eigenvectors of jax-cfd's ``fast_diagonalization.pseudoinverse`` applied
  without transposes (:func:`laplacian_pinv`).
* variable ε: conjugate gradients preconditioned by that same direct solve,
  wrapped in ``lax.custom_linear_solve`` so reverse-mode gradients are a second
  (adjoint) solve instead of a differentiated loop. With ε ≡ 1 the
  preconditioner is the exact inverse and CG stops after the initial guess.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.cfd import _jaxcfd as jc
from jaxdpi.cfd import _staggered as st
from jaxdpi.cfd._config import GasConfig

_JC_TYPES = {"periodic": "periodic", "even": "neumann", "odd": "dirichlet"}


@functools.lru_cache(maxsize=32)
def _laplacians(config: GasConfig):
    """1-D pressure Laplacian matrices (numpy) for the box's pressure BCs."""
    grid = jc.grids.Grid(config.shape, step=(config.spacing,) * 3)
    types = [tuple(_JC_TYPES[s] for s in st.pressure_sides(config, d)) for d in range(3)]
    bc = jc.boundaries.ConstantBoundaryConditions(types, [(0.0, 0.0)] * 3)
    lap = jc.array_utils.laplacian_matrix_w_boundaries(grid, grid.cell_center, bc)
    return tuple(np.asarray(m) for m in lap)


@functools.lru_cache(maxsize=32)
def _eigensystem(config: GasConfig):
    """Eigenvectors of each 1-D Laplacian and the inverse of the summed eigenvalues.

    As jax-cfd's ``fast_diagonalization.pseudoinverse`` builds them (``eigh``;
    eigenvalues below 10 machine epsilon are dropped instead of inverted).
    """
    eigenvalues, eigenvectors = zip(*map(np.linalg.eigh, _laplacians(config)))
    summed = functools.reduce(np.add.outer, eigenvalues)
    cutoff = 10 * np.finfo(np.float64).eps
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.where(abs(summed) > cutoff, 1 / summed, 0)
    return eigenvectors, inverse


def _contract(x, mat, axis):
    """``out[..k..] = Σ_j mat[k, j] x[..j..]`` along ``axis`` of a 3-D array, axis order kept."""
    shape = x.shape
    if axis == 0:
        return (mat @ x.reshape(shape[0], -1)).reshape(shape)
    if axis == 2:
        return (x.reshape(-1, shape[2]) @ mat.T).reshape(shape)
    return jnp.einsum("ky,xyz->xkz", mat, x)


def laplacian_pinv(config: GasConfig):
    """Direct pseudo-inverse of the constant-coefficient pressure Laplacian.

    Fully periodic boxes: jax-cfd's circulant (real FFT) transform. Otherwise
    the fast-diagonalisation method with the dense eigenvectors of
    :func:`_eigensystem`, contracted axis by axis in place
    (:func:`_contract`). jax-cfd's ``"matmul"`` implementation applies the
    same matrices with ``tensordot`` over the leading axis, which cycles the
    axes and made XLA on CPU transpose the right-hand side (with the
    divergence that forms it) before every product; this order gives the same
    values and halved the projection at 0.2 mm (0.10 s against 0.21 s, minima
    under load). Built at trace time (the arrays must belong to the trace
    that uses them).
    """
    if all(config.periodic(d) for d in range(3)):
        return jc.fast_diagonalization.pseudoinverse(
            list(_laplacians(config)), np.float64, hermitian=True, circulant=True
        )
    vectors, inverse = _eigensystem(config)
    vectors = [jnp.asarray(v) for v in vectors]
    inverse = jnp.asarray(inverse)

    def apply(rhs):
        out = rhs
        for axis, v in enumerate(vectors):
            out = _contract(out, v.T, axis)
        out = out * inverse
        for axis, v in enumerate(vectors):
            out = _contract(out, v, axis)
        return out

    return apply


def weighted_laplacian(config: GasConfig, eps_faces, phi):
    """∇·(ε ∇φ) at cell centres [φ/m²]; ``eps_faces`` is ε on the 3 face sets."""
    grad = st.gradient(config, phi, st.pressure_sides)
    return st.divergence(config, tuple(e * g for e, g in zip(eps_faces, grad, strict=True)))


def _remove_mean(config: GasConfig, rhs):
    # Without an outlet the Neumann/periodic problem is singular; its
    # solvability condition is a zero-mean right-hand side.
    return rhs if config.has_outlet else rhs - jnp.mean(rhs)


def _pcg(matvec, precond, b, tol, maxiter, scale):
    """Preconditioned CG from the initial guess ``precond(b)``.

    The operator and preconditioner are both negative (semi)definite here, so
    rᵀz and pᵀAp are negative; CG is unchanged by that common sign. Stops at
    ``|r| ≤ tol |b|``, after ``maxiter`` iterations, or when pᵀAp and rᵀz stop
    sharing a sign or rᵀz vanishes: that happens when the residual is already
    at round-off, e.g. in the second projection pass whose right-hand side is
    nearly zero (0/0 there produced NaN).
    """
    x = precond(b)
    r = b - matvec(x)
    z = precond(r)
    bnorm = jnp.maximum(jnp.sqrt(jnp.vdot(b, b)), scale)
    thresh = (tol * bnorm) ** 2

    def cond(c):
        _, r, _, _, rz, k, ok = c
        return (jnp.vdot(r, r) > thresh) & (k < maxiter) & ok & (rz != 0)

    def body(c):
        x, r, z, p, rz, k, _ = c
        ap = matvec(p)
        pap = jnp.vdot(p, ap)
        ok = pap * rz > 0
        alpha = jnp.where(ok, rz / jnp.where(ok, pap, 1.0), 0.0)
        x = x + alpha * p
        r = r - alpha * ap
        z = precond(r)
        rz_new = jnp.vdot(r, z)
        beta = rz_new / jnp.where(rz != 0, rz, 1.0)
        return x, r, z, z + beta * p, rz_new, k + 1, ok

    init = (x, r, z, z, jnp.vdot(r, z), 0, jnp.asarray(True))
    return jax.lax.while_loop(cond, body, init)[0]


def solve_phi(config: GasConfig, eps_faces, rhs, scale=0.0):
    """Solve ∇·(ε ∇φ) = rhs for φ at cell centres (shape ``config.shape``).

    ``scale`` [1/s]: a typical norm of a right-hand side for this flow; the CG
    tolerance is relative to ``max(|rhs|, scale)``, so a right-hand side that
    is already at round-off (second projection pass) is not iterated on.
    """
    pinv = laplacian_pinv(config)
    rhs = _remove_mean(config, rhs)
    if not config.variable_eps:
        return pinv(rhs)

    def matvec(phi):
        return _remove_mean(config, weighted_laplacian(config, eps_faces, phi))

    def precond(r):
        return _remove_mean(config, pinv(r))

    def solve(mv, b):
        return _pcg(mv, precond, b, config.cg_tol, config.cg_maxiter, scale)

    return jax.lax.custom_linear_solve(matvec, rhs, solve, symmetric=True)


def project(config: GasConfig, u_star, eps_old, eps_new, dt, weight=None):
    """Project ``u_star`` onto ε-weighted continuity.

    Args:
      u_star: face velocities after momentum and penalisation [m/s].
      eps_old, eps_new: gas volume fraction at t^n and t^{n+1}, cell centres.
      dt: time step [s] (traced).
      weight: ``None`` or 3 face arrays a ∈ (0, 1]: the correction is then
        ``u = u* − a ∇φ`` (implicit interphase drag, a = 1/(1 + Δt K), see
        :class:`jaxdpi.cfd.GasForcing`); needs ``config.variable_eps``.
    Returns:
      ``(u, phi)``: corrected face velocities [m/s] and φ = p Δt/ρ [m²/s].
    """
    eps_faces = st.faces_of_scalar(config, eps_new)
    if weight is not None:
        if not config.variable_eps:
            raise ValueError("implicit drag needs GasConfig(variable_eps=True)")
        coeff = tuple(e * a for e, a in zip(eps_faces, weight, strict=True))
    else:
        coeff = eps_faces
    mass = tuple(e * v for e, v in zip(eps_faces, u_star, strict=True))
    rhs = st.divergence(config, mass) + (eps_new - eps_old) / dt
    # |ε u|/h per cell over the box: the size of a right-hand side of order one.
    scale = jax.lax.stop_gradient(
        sum(jnp.sqrt(jnp.vdot(m, m)) for m in mass) / config.spacing
        + jnp.sqrt(jnp.vdot(eps_new - eps_old, eps_new - eps_old)) / dt
    )
    phi = solve_phi(config, coeff, rhs, scale)
    grad = st.gradient(config, phi, st.pressure_sides)
    if weight is not None:
        grad = tuple(a * g for a, g in zip(weight, grad, strict=True))
    return tuple(v - g for v, g in zip(u_star, grad, strict=True)), phi
