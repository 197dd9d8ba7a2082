"""jaxdpi: differentiable CFD-DEM simulation of dry powder inhaler dispersion.

Importing the package enables float64 in JAX (see ``jaxdpi._config``).
"""

from jaxdpi import _config  # noqa: F401  (enables x64 before anything else)

__version__ = "0.1.0"
