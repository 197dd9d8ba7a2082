"""Direct pressure solve at the screen-haler grid: three exact implementations, timed.

* ``jaxcfd``: jax-cfd's ``fast_diagonalization.pseudoinverse`` with dense
  ``"matmul"`` transforms (the solver before branch ``gasfast``);
* ``inplace``: the same eigenvectors contracted axis by axis without
  transposes (:func:`jaxdpi.cfd._pressure.laplacian_pinv`, now the default);
* ``fft``: real trigonometric transforms built from FFTs (below; tried on
  branch ``gasfast`` and not adopted: slower on this CPU).

The 1-D cell-centred Laplacians have closed-form orthonormal eigenvectors, one
real transform per pair of pressure sides ("even" = wall, "odd" = outlet):
even/even DCT-II, odd/odd DST-II (a DCT-II of (−1)^j x read backwards),
even/odd DCT-IV (half-length complex FFT with pre- and post-twiddles for even
n, a zero-padded length-2n FFT for odd n), odd/even DST-IV ((−1)^k times the
DCT-IV of x reversed), periodic: Hartley. Eigenvalues × h²: −4 sin²(π k/2n),
−4 sin²(π (k+1)/2n), −4 sin²(π (2k+1)/4n) (both mixed kinds), −4 sin²(π k/n).

Prints the largest difference of each solution from jax-cfd's and the times
(one random right-hand side; whole projection and bare solve), interleaved.

Usage: PYTHONPATH=. python experiments/gas_pressure_transforms.py [spacing] [rounds]
"""

import functools
import sys
import time

import jax
import jax.numpy as jnp
import jax.scipy.fft as jsf
import numpy as np

import jaxdpi  # noqa: F401  (x64)
from jaxdpi import cfd
from jaxdpi.cfd import _jaxcfd as jc
from jaxdpi.cfd import _pressure
from jaxdpi.cfd import _staggered as st


def _alternate(n):
    return np.where(np.arange(n) % 2 == 0, 1.0, -1.0)


def _dct4(x):
    """Orthonormal DCT-IV along the last axis (its own inverse)."""
    n = x.shape[-1]
    if n % 2 == 0:
        m = np.arange(n // 2)
        v = (x[..., 0::2] + 1j * x[..., ::-2]) * np.exp(-1j * np.pi * (4 * m + 1) / (4 * n))
        u = jnp.fft.fft(v, axis=-1) * np.exp(-1j * np.pi * m / n)
        y = jnp.stack([u.real, -u.imag[..., ::-1]], axis=-1)
        # y[..., 2k] = Re u_k, y[..., n-1-2k] = -Im u_k (n even: odd slots read
        # back to front)
        out = y.reshape(x.shape[:-1] + (n,))
    else:
        j = np.arange(n)
        pad = jnp.concatenate([x * np.exp(-1j * np.pi * j / (2 * n)), jnp.zeros_like(x)], -1)
        f = jnp.fft.fft(pad, axis=-1)[..., :n]
        out = (f * np.exp(-1j * np.pi * (2 * j + 1) / (4 * n))).real
    return out * np.sqrt(2.0 / n)


def _hartley(x):
    """Orthonormal discrete Hartley transform along the last axis (its own inverse)."""
    f = jnp.fft.fft(x, axis=-1)
    return (f.real - f.imag) / np.sqrt(x.shape[-1])


def _axis_kind(sides):
    if sides[0] == "periodic":
        return "periodic"
    return {
        ("even", "even"): "nn",
        ("odd", "odd"): "dd",
        ("even", "odd"): "nd",
        ("odd", "even"): "dn",
    }[tuple(sides)]


def _transform(kind, x, inverse):
    """Orthonormal transform of ``kind`` along the last axis of ``x``."""
    n = x.shape[-1]
    if kind == "nn":
        return (jsf.idct if inverse else jsf.dct)(x, norm="ortho")
    if kind == "dd":
        if inverse:
            return jsf.idct(x[..., ::-1], norm="ortho") * _alternate(n)
        return jsf.dct(x * _alternate(n), norm="ortho")[..., ::-1]
    if kind == "nd":
        return _dct4(x)
    if kind == "dn":
        if inverse:
            return _dct4(x * _alternate(n))[..., ::-1]
        return _dct4(x[..., ::-1]) * _alternate(n)
    return _hartley(x)


def eigenvalues(kind, n, h):
    """Eigenvalues [1/m²] of the 1-D Laplacian of ``kind`` in transform order."""
    k = np.arange(n)
    arg = {
        "nn": np.pi * k / (2 * n),
        "dd": np.pi * (k + 1) / (2 * n),
        "nd": np.pi * (2 * k + 1) / (4 * n),
        "dn": np.pi * (2 * k + 1) / (4 * n),
        "periodic": np.pi * k / n,
    }[kind]
    return -4.0 * np.sin(arg) ** 2 / h**2


@functools.lru_cache(maxsize=32)
def _inverse_eigenvalues(kinds, shape, h):
    lam = functools.reduce(
        np.add.outer, [eigenvalues(kd, n, h) for kd, n in zip(kinds, shape, strict=True)]
    )
    with np.errstate(divide="ignore"):
        return np.where(lam == 0.0, 0.0, 1.0 / lam)


def _apply_axes(kinds, x, inverse):
    for axis, kind in enumerate(kinds):
        x = jnp.moveaxis(_transform(kind, jnp.moveaxis(x, axis, -1), inverse), -1, axis)
    return x


def fft_pinv(config):
    sides = [st.pressure_sides(config, d) for d in range(3)]
    kinds = tuple(_axis_kind(s) for s in sides)
    inv = _inverse_eigenvalues(kinds, tuple(config.shape), float(config.spacing))
    return lambda rhs: _apply_axes(kinds, _apply_axes(kinds, rhs, False) * inv, True)


def jaxcfd_pinv(config):
    return jc.fast_diagonalization.pseudoinverse(
        list(_pressure._laplacians(config)), np.float64, hermitian=True, implementation="matmul"
    )


def main():
    spacing = float(sys.argv[1]) if len(sys.argv) > 1 else 0.2e-3
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    cfg = cfd.screen_haler(spacing, peak_flow_lpm=70.0).config
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    u = tuple(jax.random.normal(k, cfg.face_shape(d)) for d, k in enumerate(keys[:3]))
    rhs = jax.random.normal(keys[3], cfg.shape)
    eps = jnp.ones(cfg.shape)
    inplace = _pressure.laplacian_pinv
    fns = {}
    for name, pinv in (("jaxcfd", jaxcfd_pinv), ("inplace", inplace), ("fft", fft_pinv)):
        _pressure.laplacian_pinv = pinv  # picked up when project() is traced below
        fns[name] = jax.jit(lambda r, pinv=pinv: pinv(cfg)(r)).lower(rhs).compile()
        project = jax.jit(lambda u: _pressure.project(cfg, u, eps, eps, 1e-5)[1])
        fns[name + "_project"] = project.lower(u).compile()
    _pressure.laplacian_pinv = inplace
    ref = fns["jaxcfd"](rhs)
    print(f"grid {cfg.shape}, pressure sides {[st.pressure_sides(cfg, d) for d in range(3)]}")
    for name in ("inplace", "fft"):
        diff = float(jnp.abs(fns[name](rhs) - ref).max() / jnp.abs(ref).max())
        print(f"max |{name} - jaxcfd| / max |jaxcfd| = {diff:.2e}")
    times = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            arg = u if k.endswith("_project") else rhs
            t0 = time.perf_counter()
            jax.block_until_ready(f(arg))
            times[k].append(time.perf_counter() - t0)
    for k, v in times.items():
        print(f"{k:16s} min {min(v):.4f} s  median {np.median(v):.4f} s")


if __name__ == "__main__":
    main()
