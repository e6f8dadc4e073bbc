"""Tests for jaxsph.sph.kernels: normalisation, derivatives, symmetry, safety, dtypes."""

import jax

jax.config.update("jax_enable_x64", True)

import math  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy import integrate  # noqa: E402

from jaxsph.sph.kernels import KERNELS, AbstractKernel, make_kernel  # noqa: E402

CASES = [(name, dim) for name in KERNELS for dim in (1, 2, 3)]
IDS = [f"{name}-{dim}d" for name, dim in CASES]


@pytest.fixture(params=CASES, ids=IDS)
def kernel(request) -> AbstractKernel:
    name, dim = request.param
    return make_kernel(name, dim)


@pytest.mark.parametrize("h", [1.0, 0.37])
def test_normalisation(kernel: AbstractKernel, h: float) -> None:
    d = kernel.dim
    shell = {1: lambda r: 2.0, 2: lambda r: 2 * math.pi * r, 3: lambda r: 4 * math.pi * r**2}[d]

    w = jax.jit(kernel.w)

    def integrand(r: float) -> float:
        return float(w(r, h)) * shell(r)

    rmax = kernel.kappa * h
    # Split at q = 1 where the cubic spline changes branch.
    total = sum(
        integrate.quad(integrand, a, b, epsabs=1e-13, epsrel=1e-12, limit=200)[0]
        for a, b in [(0.0, h), (h, rmax)]
    )
    assert total == pytest.approx(1.0, abs=1e-6)


def test_dw_dr_matches_finite_difference(kernel: AbstractKernel) -> None:
    h = 0.8
    # Stay away from the q = kappa edge (Gaussian jump) and branch points.
    r = jnp.linspace(0.013, 0.98 * kernel.kappa * h, 97)
    eps = 1e-6
    fd = (kernel.w(r + eps, h) - kernel.w(r - eps, h)) / (2 * eps)
    np.testing.assert_allclose(kernel.dw_dr(r, h), fd, rtol=1e-6, atol=1e-8)
    # Also against autodiff of w.
    ad = jax.vmap(jax.grad(kernel.w), in_axes=(0, None))(r, h)
    np.testing.assert_allclose(kernel.dw_dr(r, h), ad, rtol=1e-10, atol=1e-12)


def test_values_nonnegative_and_monotone(kernel: AbstractKernel) -> None:
    r = jnp.linspace(0.0, 1.2 * kernel.kappa, 301)
    w = kernel.w(r, 1.0)
    assert bool(jnp.all(w >= 0))
    assert bool(jnp.all(kernel.dw_dr(r, 1.0) <= 0))


def test_zero_beyond_support(kernel: AbstractKernel) -> None:
    h = 0.5
    r = jnp.array([kernel.kappa * h, kernel.kappa * h * 1.0001, 10.0])
    np.testing.assert_array_equal(kernel.w(r, h), 0.0)
    np.testing.assert_array_equal(kernel.dw_dr(r, h), 0.0)
    dx = jnp.zeros((3, kernel.dim)).at[:, 0].set(r)
    np.testing.assert_array_equal(kernel.grad(dx, h), 0.0)


def test_grad_matches_direction_and_magnitude(kernel: AbstractKernel) -> None:
    key = jax.random.PRNGKey(kernel.dim)
    dx = jax.random.uniform(key, (50, kernel.dim), minval=-1.0, maxval=1.0)
    h = 0.9
    g = kernel.grad(dx, h)
    assert g.shape == dx.shape
    # grad matches autodiff of W(|dx|).
    ad = jax.vmap(jax.grad(lambda x: kernel.w(jnp.linalg.norm(x), h)))(dx)
    np.testing.assert_allclose(g, ad, rtol=1e-10, atol=1e-12)


def test_grad_is_odd(kernel: AbstractKernel) -> None:
    key = jax.random.PRNGKey(7 + kernel.dim)
    dx = jax.random.normal(key, (40, kernel.dim))
    h = jnp.full((40,), 1.1)
    np.testing.assert_allclose(kernel.grad(-dx, h), -kernel.grad(dx, h), rtol=0, atol=1e-14)


def test_grad_zero_and_differentiable_at_origin(kernel: AbstractKernel) -> None:
    zero = jnp.zeros(kernel.dim)
    g = kernel.grad(zero, 1.0)
    np.testing.assert_array_equal(g, 0.0)
    jac = jax.jacfwd(kernel.grad)(zero, 1.0)
    assert bool(jnp.all(jnp.isfinite(jac)))
    scalar = jax.grad(lambda x, h: jnp.sum(kernel.grad(x, h)), argnums=(0, 1))(zero, 1.0)
    assert all(bool(jnp.all(jnp.isfinite(s))) for s in scalar)
    # w and dw_dr at r = 0 are finite under grad too.
    assert math.isfinite(float(jax.grad(kernel.w)(0.0, 1.0)))
    assert math.isfinite(float(jax.grad(kernel.dw_dr, argnums=1)(0.0, 1.0)))


def test_jit_and_broadcast(kernel: AbstractKernel) -> None:
    dx = jnp.ones((4, 3, kernel.dim)) * 0.3
    h = jnp.linspace(0.5, 1.5, 3)
    g = jax.jit(lambda k, x, hh: k.grad(x, hh))(kernel, dx, h)
    assert g.shape == (4, 3, kernel.dim)
    np.testing.assert_allclose(g, kernel.grad(dx, h))


def test_float32_preserved(kernel: AbstractKernel) -> None:
    r = jnp.linspace(0.0, 2.5, 11, dtype=jnp.float32)
    h = jnp.float32(1.0)
    assert kernel.w(r, h).dtype == jnp.float32
    assert kernel.dw_dr(r, h).dtype == jnp.float32
    dx = jnp.ones((5, kernel.dim), dtype=jnp.float32)
    assert kernel.grad(dx, h).dtype == jnp.float32
    # Python-scalar h must not promote either.
    assert kernel.w(r, 1.0).dtype == jnp.float32
    assert kernel.grad(dx, 0.5).dtype == jnp.float32
    assert jax.grad(lambda x: jnp.sum(kernel.grad(x, h)))(dx).dtype == jnp.float32


def test_cubic_reference_values() -> None:
    k = make_kernel("cubic", 3)
    # W(0, h) = 1/(pi h^3); W(h, h) = 0.25/(pi h^3).
    assert float(k.w(0.0, 2.0)) == pytest.approx(1 / (math.pi * 8))
    assert float(k.w(2.0, 2.0)) == pytest.approx(0.25 / (math.pi * 8))


def test_kappa() -> None:
    assert {n: make_kernel(n, 2).kappa for n in KERNELS} == {
        "cubic": 2.0,
        "quadratic": 2.0,
        "gaussian": 3.0,
        "wendland": 2.0,
    }


@pytest.mark.parametrize("name", ["spline", "", "Cubic", None])
def test_bad_name(name) -> None:
    with pytest.raises(ValueError, match="cubic, quadratic, gaussian, wendland"):
        make_kernel(name, 2)


@pytest.mark.parametrize("dim", [0, 4, -1, 2.5, True])
def test_bad_dim(dim) -> None:
    with pytest.raises(ValueError, match="dim"):
        make_kernel("cubic", dim)
