"""Floating-point precision is the caller's choice (issue #10 item 5).

``import jaxsph`` does not touch JAX's global ``jax_enable_x64`` flag, so a
user's own JAX code in the same process keeps the precision it asked for.
jaxsph enables float64 only where it runs a float64 configuration
(``run.dtype = "float64"``, the default): :func:`jaxsph.api.build` /
:func:`jaxsph.api.simulate`, :func:`jaxsph.builder.assemble` with
``dtype=float64``, the ``jaxsph`` command line and the calibration scripts
call :func:`require_float64`.  A float32 configuration leaves the
flag as it is.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["PrecisionError", "require_float64", "float64_enabled"]


class PrecisionError(RuntimeError):
    """A float64 run was asked for but JAX cannot give float64 here."""


def float64_enabled() -> bool:
    """Whether JAX creates float64 arrays in the current context (global flag
    *and* any ``jax.enable_x64`` context manager in force)."""
    return jnp.zeros((), jnp.float64).dtype == jnp.float64 if jax.config.jax_enable_x64 else False


def require_float64(what: str = "a float64 run") -> None:
    """Enable JAX's float64 (``jax_enable_x64``) for ``what``, or raise
    :class:`PrecisionError` if it stays disabled (e.g. inside
    ``jax.enable_x64(False)``) — never run a float64 config silently in float32.

    Enabling the flag is process-wide (JAX has no narrower switch that covers
    jitted code run later); it is done here, where a float64 run starts,
    rather than at import."""
    if not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)
    if not jax.config.jax_enable_x64 or jnp.zeros((), jnp.float64).dtype != jnp.float64:
        raise PrecisionError(
            f"{what} needs float64, but JAX's float64 (jax_enable_x64) is disabled here and could not be enabled "
            "(a jax.enable_x64(False) context?); set run.dtype = \"float32\" or run outside that context")
