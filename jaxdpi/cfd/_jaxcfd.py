"""The one adapter through which jaxdpi reaches jax-cfd.

jax-cfd 0.2.1 (the registry release; the project is unmaintained) still calls
``jax.tree_map``, ``jax.tree_unflatten``, ``jax.tree_flatten``,
``jax.tree_leaves`` and ``jax.tree_structure``, which current JAX removed; its
Smagorinsky, forcing and array-utility paths fail with ``AttributeError``.
Before importing it we put the ``jax.tree_util`` equivalents back under the old
names (only where they are missing, so a JAX that still has them is untouched).

No other jaxdpi module imports ``jax_cfd``: import the names below from here.
"""

from __future__ import annotations

import jax
import jax.tree_util as _tu

_RESTORED = {
    "tree_map": _tu.tree_map,
    "tree_unflatten": _tu.tree_unflatten,
    "tree_flatten": _tu.tree_flatten,
    "tree_leaves": _tu.tree_leaves,
    "tree_structure": _tu.tree_structure,
}
for _name, _fn in _RESTORED.items():
    if not hasattr(jax, _name):
        setattr(jax, _name, _fn)

from jax_cfd.base import (  # noqa: E402  (must follow the restoration above)
    advection,
    array_utils,
    boundaries,
    diffusion,
    equations,
    fast_diagonalization,
    finite_differences,
    funcutils,
    grids,
    initial_conditions,
    pressure,
    subgrid_models,
)

__all__ = [
    "advection",
    "array_utils",
    "boundaries",
    "diffusion",
    "equations",
    "fast_diagonalization",
    "finite_differences",
    "funcutils",
    "grids",
    "initial_conditions",
    "pressure",
    "subgrid_models",
]
