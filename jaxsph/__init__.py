"""jaxsph — differentiable Total-Lagrangian SPH for metals under shock.

Internal units: cm, g, µs (stress in Mbar).  See README.md.
"""

import jax as _jax

# Float64 is the default on CPU (SPEC §0); float32 runs cast explicitly.
_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
