"""Package-wide numerics settings.

Overlaps in DEM are nanometres at positions of centimetres; float32 cannot resolve
them, so jaxdpi runs in float64. Importing :mod:`jaxdpi` enables x64 once.
"""

import jax

jax.config.update("jax_enable_x64", True)
