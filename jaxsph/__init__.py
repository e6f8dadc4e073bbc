"""jaxsph — differentiable Total-Lagrangian SPH for metals under shock.

Internal units: cm, g, µs (stress in Mbar).  See README.md.

Precision is the caller's choice: importing jaxsph leaves JAX's
``jax_enable_x64`` flag alone; a float64 config (``run.dtype``, the default)
enables it where it runs (``api.build``/``simulate``, the CLI) — see
:mod:`jaxsph.precision`.
"""

__version__ = "0.1.0"
