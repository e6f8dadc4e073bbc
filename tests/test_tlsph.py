"""TL-SPH operators: patch test, correction-matrix numbers, conservation."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import builder, materials
from jaxsph.boundaries import contact
from jaxsph.solvers import tlsph
from jaxsph.sph.ghosts import extend_vector
from jaxsph.sph.ghosts import SymmetryPlane
from jaxsph.sph.ghosts import extended_positions
from jaxsph.time.scan import advance


def _block(dim, planes=False, dtype=jnp.float64, vel=None):
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"], dtype)
    dx = 0.01
    X = builder.lattice_block([0.0] * dim, [0.08] * dim, dx, dim)
    sp = [SymmetryPlane(a, 0.0) for a in range(1, dim)] if planes else []
    body = builder.Body("b", X, dx, 0, vel if vel is not None else (0.0,) * dim)
    return builder.assemble([body], (cu,), dim=dim, symmetry_planes=sp, dtype=dtype)


@pytest.mark.parametrize("dim,planes", [(1, False), (2, False), (3, False), (2, True), (3, True)])
def test_patch_linear_field_exact_everywhere(dim, planes):
    """Corrected gradients reproduce grad(u) = A for u = A X at every particle,
    free surfaces (and symmetry planes, for an A that respects them) included."""
    sim = _block(dim, planes)
    g = sim.geom
    rng = np.random.default_rng(0)
    A = rng.normal(0, 0.01, (dim, dim))
    if planes:  # a field symmetric about the planes: no shear across them
        for a in range(1, dim):
            A[a, :a] = A[:a, a] = 0.0
            A[a, a + 1:] = A[a + 1:, a] = 0.0
    u = jnp.asarray(np.asarray(g.X) @ A.T)
    wb = g.mask.astype(u.dtype)
    L = tlsph.correction_matrix(g, wb)
    gt = tlsph.corrected_gradient(g, L)
    ue = extend_vector(u, g)  # ghosts: the reflected field about the planes through 0
    grad = tlsph.gradient_sum(ue, u, gt, g, wb)
    np.testing.assert_allclose(np.asarray(grad), np.broadcast_to(A, grad.shape), atol=1e-13)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_patch_linear_field_exact_float32(dim):
    """The patch test in float32 (a float32 build, ``dtype=float32``): the
    corrected gradient of u = A X is A to round-off of float32.  Tolerance
    2e-5 |A|max, ~170 ε32 (ε32 = 1.19e-7): the gradient is a sum over up to
    ~120 bonds (3-D, h = 1.3 Δx) of terms of size |A|, then multiplied by the
    correction matrix's inverse (measured 4.6e-7, 7.3e-7, 1.3e-6 |A| in
    1-, 2-, 3-D); float64 passes the same test at 1e-13 absolute."""
    sim = _block(dim, dtype=jnp.float32)
    g = sim.geom
    assert g.X.dtype == jnp.float32 and g.grad0.dtype == jnp.float32
    A = np.random.default_rng(0).normal(0, 0.01, (dim, dim)).astype(np.float32)
    u = jnp.asarray(np.asarray(g.X) @ A.T, jnp.float32)
    wb = g.mask.astype(u.dtype)
    gt = tlsph.corrected_gradient(g, tlsph.correction_matrix(g, wb))
    grad = tlsph.gradient_sum(extend_vector(u, g), u, gt, g, wb)
    assert grad.dtype == jnp.float32
    err = np.abs(np.asarray(grad, np.float64) - A.astype(np.float64)).max() / np.abs(A).max()
    print(f"float32 patch test, {dim}-D: max error {err:.2e} |A|")
    assert err < 2e-5


def test_correction_numbers_1d():
    """theory §2: Σ V0_j g_ij (X_j - X_i) is 1.02 in a 1-D interior with
    h = 1.3 Δx and about 0.5 at a free surface (cubic spline)."""
    sim = _block(1)
    g = sim.geom
    M = np.einsum("nk,nka,nkb->nab", np.asarray(jnp.where(g.mask, g.V0[g.nbr], 0.0)), np.asarray(g.grad0), np.asarray(g.dX))[:, 0, 0]
    assert M[len(M) // 2] == pytest.approx(1.02, abs=0.005)
    assert M[0] == pytest.approx(0.5, abs=0.03)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_momentum_conserved_to_roundoff(dim):
    """Random velocities (bulk + contact with a second body): the pair forces
    are antisymmetric, so total momentum stays at round-off."""
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"])
    dx = 0.01
    A = builder.lattice_block([0.0] * dim, [0.06] * dim, dx, dim)
    B = builder.lattice_block([0.061] + [0.0] * (dim - 1), [0.12] + [0.06] * (dim - 1), dx, dim)
    sim = builder.assemble([builder.Body("a", A, dx, 0, (0.02,) + (0.0,) * (dim - 1)),
                            builder.Body("b", B, dx, 0)], (cu,), dim=dim)
    rng = np.random.default_rng(1)
    v = sim.state.v + jnp.asarray(rng.normal(0, 2e-3, sim.state.v.shape))
    carry = sim.carry
    carry = type(carry)(state=type(carry.state)(**{**carry.state.__dict__, "v": v}), clist=carry.clist,
                        errors=carry.errors, step=carry.step)
    p0 = np.asarray(jnp.sum(sim.geom.mass[:, None] * v, 0))
    c, rec = advance(carry, sim.params, sim.geom, sim.static, 20, 10)
    p = rec[3]
    scale = float(jnp.sum(sim.geom.mass) * jnp.max(jnp.abs(v)))
    assert np.max(np.abs(p - p0)) / scale < 1e-13
    # something did happen: the contact engaged (bodies hit) and the stress is nonzero
    assert float(jnp.max(jnp.abs(c.state.p))) > 1e-4


def test_contact_force_is_repulsive_only():
    """Pointwise: no force beyond r_c = (ℓ_i + ℓ_j)/2, a push apart below it,
    equal and opposite on the pair, spring k = K/ℓ per unit area for like
    particles (K the longitudinal modulus)."""
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"])
    dx = 0.01
    for gap, expect in ((0.002, 0.0), (-0.001, 1.0)):
        sim = builder.assemble([builder.Body("a", builder.lattice_block([-dx], [dx], dx, 1), dx, 0),
                                builder.Body("b", builder.lattice_block([dx + gap], [3 * dx + gap], dx, 1), dx, 0)],
                               (cu,), dim=1)
        g = sim.geom
        x = g.X
        xe = extended_positions(x, g)
        act = contact.active_pairs(sim.carry.clist, ~g.mask)
        fs, fd, pe = contact.contact_force(xe, jnp.zeros_like(xe), sim.carry.clist, act, g, sim.params.contact, 1)
        fs = np.asarray(fs)[:, 0]  # particles: a0, a1 | b0, b1; a1 and b0 face each other
        assert fs[1] == pytest.approx(-fs[2], abs=1e-18)
        assert fs[0] == 0.0 and fs[3] == 0.0
        if expect == 0.0:
            assert fs[1] == 0.0 and float(pe) == 0.0
        else:
            K = float(g.K_c[0])
            assert fs[1] == pytest.approx(-K / dx * 0.001, rel=1e-12)  # pushes a (left) to -x
            assert float(pe) == pytest.approx(0.5 * K / dx * 0.001**2, rel=1e-12)


def test_regularised_correction_exact_in_bulk_bounded_when_collinear():
    """``correction_matrix(regularise=True)`` (damaged 2-D/3-D bodies) is
    exactly ``M⁻¹`` on the undamaged lattice (its conditioning is >= 0.65,
    above REG_START = 0.3), and where only collinear bonds are left (cond =
    0) it is finite and bounded: each singular value σ/(σ² + ε²) <= 1/(2ε),
    ε = REG_EPS·max|M| — where the plain inverse falls back to the identity."""
    sim = _block(2)
    g = sim.geom
    wb = g.mask.astype(jnp.float64)
    exact = tlsph.correction_matrix(g, wb)
    reg = tlsph.correction_matrix(g, wb, regularise=True)
    assert float(jnp.max(tlsph.conditioning(g, wb))) <= 1.0 + 1e-12
    assert float(jnp.min(tlsph.conditioning(g, wb))) > tlsph.REG_START
    np.testing.assert_array_equal(np.asarray(reg), np.asarray(exact))
    # keep only bonds along ±x: M has rank 1
    dX = np.asarray(g.dX)
    along = np.abs(dX[..., 1]) < 1e-12 * np.maximum(np.abs(dX[..., 0]), 1e-30)
    wl = jnp.asarray(np.asarray(g.mask) & along, jnp.float64)
    i = int(np.argmax(np.asarray(wl).sum(1)))
    cond = float(tlsph.conditioning(g, wl)[i])
    assert cond < 1e-10
    M = np.einsum("k,ka,kb->ab", np.asarray(g.V0[g.nbr[i]] * wl[i]), np.asarray(g.grad0[i]), dX[i])
    L = np.asarray(tlsph.correction_matrix(g, wl, regularise=True)[i])
    eps = tlsph.REG_EPS * np.abs(M).max()
    assert np.all(np.isfinite(L))
    assert np.linalg.norm(L, 2) <= 1.0 / (2 * eps) * (1 + 1e-12)
    # the supported direction is still measured: L_xx M_xx = σ²/(σ² + ε²)
    np.testing.assert_allclose(L[0, 0] * M[0, 0], M[0, 0] ** 2 / (M[0, 0] ** 2 + eps**2), rtol=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_partner_gathers_match_tensor_gathers(dim):
    """The internal force gathers the partner's term ``t`` (``d`` numbers per
    bond) and the hourglass force the partner's ``δ`` (one): both equal the
    formulas that gather the partner's ``P L`` or ``F`` (``d²``), symmetry
    planes (ghost reflections) included, to round-off."""
    from jaxsph.sph.ghosts import extend_tensor

    sim = _block(dim, planes=True)
    g = sim.geom
    n = g.X.shape[0]
    rng = np.random.default_rng(3)
    F = jnp.eye(dim) + jnp.asarray(rng.normal(0, 0.05, (n, dim, dim)))
    P = jnp.asarray(rng.normal(0, 1e-3, (n, dim, dim)))
    wb = g.mask.astype(F.dtype)
    x = g.X + jnp.asarray(rng.normal(0, 1e-3, (n, dim)))
    xe = extended_positions(x, g)
    E = jnp.asarray(rng.uniform(1.0, 2.0, n))
    Ee = jnp.concatenate([E, E[g.ghost_src]])
    # reference formulas: the partner's tensors gathered through the ghost map
    B = jnp.einsum("nab,nbc->nac", P, g.L0)
    Be = extend_tensor(B, g)
    c = wb * g.V0[:n, None] * g.V0[g.nbr]
    f_ref = jnp.sum(c[..., None] * jnp.einsum("nkab,nkb->nka", B[:, None] + Be[g.nbr], g.grad0), axis=1)
    Fe = extend_tensor(F, g)
    xij = xe[g.nbr] - x[:, None]
    xhat = xij / jnp.sqrt(jnp.where(g.mask, jnp.sum(xij**2, -1), 1.0))[..., None]
    delta = (jnp.sum((jnp.einsum("nab,nkb->nka", F, g.dX) - xij) * xhat, -1)
             + jnp.sum((jnp.einsum("nkab,nkb->nka", Fe[g.nbr], g.dX) - xij) * xhat, -1))
    R2 = jnp.where(g.mask, jnp.sum(g.dX**2, -1), 1.0)
    ch = 0.5 * 0.7 * wb * g.V0[:n, None] * g.V0[g.nbr] * g.w0 * 0.5 * (E[:, None] + Ee[g.nbr]) / R2
    h_ref = -jnp.einsum("nk,nka->na", ch * delta, xhat)
    f = tlsph.internal_force(P, g.L0, g, wb)
    h = tlsph.hourglass_force(F, xe, x, g, wb, E, Ee, 0.7)
    assert g.ghost_src.shape[0] > 0
    np.testing.assert_allclose(np.asarray(f), np.asarray(f_ref), rtol=0, atol=1e-13 * float(jnp.max(jnp.abs(f_ref))))
    np.testing.assert_allclose(np.asarray(h), np.asarray(h_ref), rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(h_ref))))
