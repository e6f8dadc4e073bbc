"""Floating-point precision is the caller's choice.

``import jaxsph`` does not touch JAX's global ``jax_enable_x64`` flag, so a
user's own JAX code in the same process keeps the precision it asked for.
jaxsph enables float64 only where it runs a float64 configuration
(``run.dtype = "float64"``, the default): :func:`jaxsph.api.build` /
:func:`jaxsph.api.simulate`, :func:`jaxsph.builder.assemble` with
``dtype=float64``, the ``jaxsph`` command line and the calibration scripts
call :func:`require_float64`.  A float32 configuration leaves the
flag as it is.

:func:`setup_jit` compiles a set-up stage so that it gives the bytes of its
op-by-op evaluation (the builder's and :func:`jaxsph.sph.bonds.bond_geometry`'s).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

__all__ = ["PrecisionError", "require_float64", "float64_enabled", "setup_jit"]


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


# primitives that XLA:CPU may evaluate by approximations emitted into the
# program, whose rounding can depend on the optimisation level (measured: the
# Gaussian kernel's exp in 2-D/3-D; `pow` is not one of them: it is a call of
# the C library's pow, the same function at any level)
_APPROXIMATED = frozenset({
    "exp", "exp2", "expm1", "log", "log1p", "tanh", "logistic", "erf", "erfc", "erf_inv", "sin", "cos", "tan",
    "asin", "acos", "atan", "atan2", "sinh", "cosh", "asinh", "acosh", "atanh", "cbrt", "rsqrt", "lgamma", "digamma",
    "igamma", "igammac", "random_gamma_grad", "bessel_i0e", "bessel_i1e", "polygamma", "zeta"})


def _approximates(jaxpr) -> bool:
    """Whether ``jaxpr`` (or a jaxpr inside it) uses an :data:`_APPROXIMATED` primitive."""
    from jax.extend.core import jaxprs_in_params

    return any(e.primitive.name in _APPROXIMATED or any(_approximates(j) for j in jaxprs_in_params(e.params))
               for e in jaxpr.eqns)


def setup_jit(fun=None, *, static_argnums=()):
    """``fun`` as one program compiled at LLVM optimisation level 0: a stage
    of the set-up with the bytes of its op-by-op evaluation.

    Op by op, each operation of a stage compiled its own small program
    (~30 ms each); one program per stage compiles once.  At the default
    level LLVM contracts a multiply and an add of a fused loop into one FMA,
    which rounds once: other bytes than op by op (measured); at level 0 it
    does not.  A stage that uses a transcendental function (:data:`_APPROXIMATED`:
    the Gaussian kernel's or JWL's ``exp``, ...) still runs op by op
    (``tests/test_setup_stages.py``)."""
    if fun is None:
        return functools.partial(setup_jit, static_argnums=static_argnums)
    jitted = jax.jit(fun, static_argnums=static_argnums, compiler_options={"xla_backend_optimization_level": 0,
                                                                               "xla_cpu_use_fusion_emitters": True})
    approximates = {}  # traced jaxpr -> whether it approximates (the trace is cached by jax)

    @functools.wraps(fun)
    def call(*args):
        jaxpr = jitted.trace(*args).jaxpr
        if jaxpr not in approximates:
            approximates[jaxpr] = _approximates(jaxpr.jaxpr)
        return fun(*args) if approximates[jaxpr] else jitted(*args)

    return call
