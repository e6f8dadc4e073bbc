"""SPH smoothing kernels W(r, h) in one, two and three dimensions.

Every kernel is radially symmetric with compact support ``r < kappa * h``,
written in terms of ``q = r / h``:

    W(r, h) = (b_d / h**d) * f(q),        dW/dr = (b_d / h**(d+1)) * f'(q)

with ``b_d`` chosen so that ``integral W dV = 1`` over the support. Lengths may
be in any consistent unit (``r``, ``h`` and ``dx`` share it); ``W`` then has
units of 1/length**d and ``dW/dr`` of 1/length**(d+1).

Kernels are equinox modules whose only field, ``dim``, is static, so they can be
passed through ``jax.jit`` as ordinary pytrees. All constants are Python floats
(weakly typed), so float32 inputs give float32 outputs.

Sources:
  * Cubic B-spline: Monaghan & Lattanzio (1985), A&A 149, 135; Monaghan (1992),
    ARA&A 30, 543.
  * Quadratic: Johnson, Stryk & Beissel (1996), CMAME 139, 347.
  * Gaussian: Gingold & Monaghan (1977), MNRAS 181, 375; here truncated at
    q = 3 and renormalised exactly over the truncated support.
  * Wendland C2: Wendland (1995), Adv. Comput. Math. 4, 389; Dehnen & Aly
    (2012), MNRAS 425, 1068 (1-D form (1 - q/2)^3 (1.5 q + 1)).
"""

from __future__ import annotations

import abc
import math
from typing import ClassVar, final

import equinox as eqx
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

__all__ = [
    "AbstractKernel",
    "CubicSpline",
    "Quadratic",
    "Gaussian",
    "WendlandQuintic",
    "make_kernel",
    "KERNELS",
]

KERNELS: tuple[str, ...] = ("cubic", "quadratic", "gaussian", "wendland")
_DIMS: tuple[int, ...] = (1, 2, 3)


class AbstractKernel(eqx.Module):
    """Radially symmetric, compactly supported SPH kernel.

    Subclasses provide the dimensionless shape ``_f(q)``, its derivative
    ``_df(q)`` (both only evaluated meaningfully for ``0 <= q < kappa``; they
    are masked to zero outside) and the normalisation ``norm`` (``b_d``).

    Attributes:
        dim: spatial dimension, 1, 2 or 3 (static).
        kappa: support radius in units of h (class constant).
    """

    dim: int = eqx.field(static=True)
    kappa: ClassVar[float]

    def __check_init__(self) -> None:
        if self.dim not in _DIMS:
            raise ValueError(
                f"{type(self).__name__}: dim must be one of {_DIMS}, got {self.dim!r}"
            )

    @property
    @abc.abstractmethod
    def norm(self) -> float:
        """Dimensionless normalisation b_d (Python float)."""

    @abc.abstractmethod
    def _f(self, q: Array) -> Array:
        """Dimensionless kernel shape f(q) on the support."""

    @abc.abstractmethod
    def _df(self, q: Array) -> Array:
        """df/dq on the support."""

    def w(self, r: ArrayLike, h: ArrayLike) -> Array:
        """Kernel value W(r, h).

        Args:
            r: distances, ``r >= 0``, any shape [length].
            h: smoothing lengths, broadcastable against ``r`` [length].

        Returns:
            W with the broadcast shape of ``r`` and ``h`` [1/length**dim].
        """
        r = jnp.asarray(r)
        h = jnp.asarray(h)
        q = r / h
        inside = q < self.kappa
        # Clamp q so the unused branch never produces inf/NaN (which would
        # poison gradients through jnp.where).
        qs = jnp.where(inside, q, 0.0)
        return jnp.where(inside, self.norm * self._f(qs) / h**self.dim, 0.0)

    def dw_dr(self, r: ArrayLike, h: ArrayLike) -> Array:
        """Radial derivative dW/dr (<= 0 on the support, 0 outside).

        Args:
            r: distances, ``r >= 0``, any shape [length].
            h: smoothing lengths, broadcastable against ``r`` [length].

        Returns:
            dW/dr with the broadcast shape of ``r`` and ``h``
            [1/length**(dim+1)].
        """
        r = jnp.asarray(r)
        h = jnp.asarray(h)
        q = r / h
        inside = q < self.kappa
        qs = jnp.where(inside, q, 0.0)
        return jnp.where(
            inside, self.norm * self._df(qs) / h ** (self.dim + 1), 0.0
        )

    def grad(self, dx: ArrayLike, h: ArrayLike) -> Array:
        """Gradient of W with respect to x_i, ``dW/dr * dx / r``.

        Args:
            dx: separation vectors ``x_i - x_j``, shape ``[..., dim]`` [length].
            h: smoothing lengths, broadcastable against ``dx[..., 0]``
                [length].

        Returns:
            grad_{x_i} W, shape ``[..., dim]`` [1/length**(dim+1)]. Exactly
            zero at ``r = 0`` (self-interaction) and beyond the support; its
            own derivatives are finite at ``r = 0``.
        """
        dx = jnp.asarray(dx)
        h = jnp.asarray(h)
        r2 = jnp.sum(dx * dx, axis=-1)
        nonzero = r2 > 0
        # Double-where: sqrt and the 1/r division only ever see r2 > 0, so
        # neither the value nor jax.grad of it can be NaN at r = 0.
        r = jnp.sqrt(jnp.where(nonzero, r2, 1.0))
        factor = jnp.where(nonzero, self.dw_dr(r, h) / r, 0.0)
        return factor[..., None] * dx


@final
class CubicSpline(AbstractKernel):
    """Cubic B-spline (M4), support 2h.

    f(q) = 1 - 1.5 q^2 + 0.75 q^3 (0 <= q < 1); 0.25 (2 - q)^3 (1 <= q < 2).
    b_d = 2/3, 10/(7 pi), 1/pi for d = 1, 2, 3.
    """

    kappa: ClassVar[float] = 2.0

    @property
    def norm(self) -> float:
        return (2.0 / 3.0, 10.0 / (7.0 * math.pi), 1.0 / math.pi)[self.dim - 1]

    def _f(self, q: Array) -> Array:
        return jnp.where(
            q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3, 0.25 * (2.0 - q) ** 3
        )

    def _df(self, q: Array) -> Array:
        return jnp.where(q < 1.0, -3.0 * q + 2.25 * q**2, -0.75 * (2.0 - q) ** 2)


@final
class Quadratic(AbstractKernel):
    """Quadratic kernel of Johnson, Stryk & Beissel (1996), support 2h.

    f(q) = 3/16 q^2 - 3/4 q + 3/4 (0 <= q < 2); b_d = 1, 2/pi, 5/(4 pi).
    Its derivative does not vanish at q = 0 (a cusp), which grad() handles
    by returning 0 there.
    """

    kappa: ClassVar[float] = 2.0

    @property
    def norm(self) -> float:
        return (1.0, 2.0 / math.pi, 5.0 / (4.0 * math.pi))[self.dim - 1]

    def _f(self, q: Array) -> Array:
        return 0.1875 * q**2 - 0.75 * q + 0.75

    def _df(self, q: Array) -> Array:
        return 0.375 * q - 0.75


def _gaussian_norm(dim: int, qmax: float) -> float:
    """1 / integral of exp(-q^2) over the d-ball of radius qmax (closed form)."""
    erf = math.erf(qmax)
    tail = math.exp(-(qmax**2))
    if dim == 1:
        integral = math.sqrt(math.pi) * erf
    elif dim == 2:
        integral = math.pi * (1.0 - tail)
    else:
        # 4 pi int_0^a q^2 e^{-q^2} dq = 4 pi (sqrt(pi)/4 erf(a) - a/2 e^{-a^2})
        integral = math.pi**1.5 * erf - 2.0 * math.pi * qmax * tail
    return 1.0 / integral


@final
class Gaussian(AbstractKernel):
    """Gaussian exp(-q^2) truncated at q = 3 and renormalised, support 3h.

    b_d is the exact reciprocal of the truncated integral (slightly larger
    than the untruncated pi^{-d/2}). W jumps by ~b_d e^{-9} ~ 1e-4 b_d at
    q = 3; this is the usual price of truncating a Gaussian.
    """

    kappa: ClassVar[float] = 3.0

    @property
    def norm(self) -> float:
        return _gaussian_norm(self.dim, self.kappa)

    def _f(self, q: Array) -> Array:
        return jnp.exp(-(q**2))

    def _df(self, q: Array) -> Array:
        return -2.0 * q * jnp.exp(-(q**2))


@final
class WendlandQuintic(AbstractKernel):
    """Wendland C2 kernel, support 2h.

    2-D/3-D: f(q) = (1 - q/2)^4 (2 q + 1), b_d = 7/(4 pi), 21/(16 pi).
    1-D:     f(q) = (1 - q/2)^3 (1.5 q + 1), b_1 = 5/8 (the 1-D C2 function;
    the 2-D/3-D polynomial is not positive definite in 1-D).
    """

    kappa: ClassVar[float] = 2.0

    @property
    def norm(self) -> float:
        return (5.0 / 8.0, 7.0 / (4.0 * math.pi), 21.0 / (16.0 * math.pi))[
            self.dim - 1
        ]

    def _f(self, q: Array) -> Array:
        s = 1.0 - 0.5 * q
        if self.dim == 1:
            return s**3 * (1.5 * q + 1.0)
        return s**4 * (2.0 * q + 1.0)

    def _df(self, q: Array) -> Array:
        s = 1.0 - 0.5 * q
        if self.dim == 1:
            # d/dq [s^3 (1.5q+1)] = -1.5 s^2 (1.5q+1) + 1.5 s^3 = -3 q s^2
            return -3.0 * q * s**2
        # d/dq [s^4 (2q+1)] = -2 s^3 (2q+1) + 2 s^4 = -5 q s^3
        return -5.0 * q * s**3


_KERNEL_CLASSES: dict[str, type[AbstractKernel]] = {
    "cubic": CubicSpline,
    "quadratic": Quadratic,
    "gaussian": Gaussian,
    "wendland": WendlandQuintic,
}


def make_kernel(name: str, dim: int) -> AbstractKernel:
    """Build a kernel by name.

    Args:
        name: one of ``KERNELS`` ("cubic", "quadratic", "gaussian", "wendland").
        dim: spatial dimension, 1, 2 or 3.

    Raises:
        ValueError: unknown name or unsupported dimension.
    """
    try:
        cls = _KERNEL_CLASSES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown kernel {name!r}; valid names are {', '.join(KERNELS)}"
        ) from None
    if isinstance(dim, bool) or dim not in _DIMS:
        raise ValueError(
            f"kernel {name!r}: dim must be one of {_DIMS}, got {dim!r}"
        )
    return cls(dim=int(dim))
