"""Packings with exact volume, and the UL–TL coupling (issue #13 part 2):
mass, momentum and energy conservation of a coupled run, an intact wall
that no product particle crosses, pair-force antisymmetry."""

import math

import numpy as np
import pytest

from jaxsph.sph import packing


@pytest.mark.parametrize("name", ["radial", "radial4", "square", "hexagonal"])
@pytest.mark.parametrize("r_in", [0.0, 3.81])
def test_packing_exact_area(name, r_in):
    R, dx = 5.715, 0.19
    X, V = packing.PACKINGS[name](r_in, R, dx)
    assert X.shape == (len(V), 2)
    assert abs(V.sum() - math.pi * (R**2 - r_in**2)) <= 1e-12 * math.pi * R**2
    r = np.hypot(X[:, 0], X[:, 1])
    assert r.min() >= r_in - 1e-12 and r.max() < R
    # particle volumes close to the nominal spacing squared (equal-volume rings / lattice)
    assert np.all(np.abs(V / dx**2 - 1) < 0.25) or name.startswith("radial")


@pytest.mark.parametrize("name", ["radial4", "square"])
@pytest.mark.parametrize("r_in", [0.0, 3.81])
def test_quadrant_of_symmetric_packing(name, r_in):
    """The quarter sector (``mock.sector = quarter``): a packing symmetric
    under ``x → -x`` and ``y → -y`` with no particle on the planes; its
    quadrant is exactly a quarter (count and area to round-off); the radial
    packing (a particle on the axis) and the hexagonal one (particles on
    ``y = 0``) are refused."""
    R, dx = 5.715, 0.19
    X, V = packing.PACKINGS[name](r_in, R, dx)
    Xq, Vq = packing.quadrant(X, V)
    assert 4 * len(Xq) == len(X) and np.all(Xq > 0)
    assert abs(4 * Vq.sum() - math.pi * (R**2 - r_in**2)) <= 1e-12 * math.pi * R**2
    for bad in ("radial", "hexagonal"):
        with pytest.raises(ValueError, match="symmetry plane"):
            packing.quadrant(*packing.PACKINGS[bad](r_in, R, dx))
    Xs = X.copy()
    Xs[0] *= 1.01  # one particle moved: no longer symmetric
    with pytest.raises(ValueError, match="not symmetric"):
        packing.quadrant(Xs, V)


def test_radial_packing_structure():
    """Centre particle + K rings (thesis rad_mesh: 20 rings over the 3.81 cm
    charge at 1.8585 mm), equal volumes within a ring, ~2πk particles on ring k."""
    R = 3.81
    X, V = packing.radial(0.0, R, 0.18585)
    r = np.round(np.hypot(X[:, 0], X[:, 1]), 9)
    radii = np.unique(r)
    assert radii[0] == 0 and len(radii) == 21  # centre + 20 rings
    for k, rk in enumerate(radii[1:], start=1):
        on = r == rk
        assert np.allclose(V[on], V[on][0], rtol=1e-14)
        assert abs(on.sum() - 2 * math.pi * k) <= 1
    assert abs(V.sum() - math.pi * R**2) < 1e-12


def test_rows_3d_exact_volume():
    X, V = packing.rows("radial", 3.81, 5.715, 9.0, 29.3, 0.19)
    assert X.shape[1] == 3
    assert abs(V.sum() - math.pi * (5.715**2 - 3.81**2) * 20.3) < 1e-10


# ---- the coupled run -----------------------------------------------------------

def _small(damage="none", t_end=6.0, **sets):
    from jaxsph import api

    cfg = api.config_for("mock-holt")
    base = {"mock.inner_radius": 10.0, "mock.outer_radius": 15.0, "sph.spacing": 1.25, "run.t_end": t_end,
            "run.output_dt": 0.5, "damage.model": damage}
    base.update(sets)
    for k, v in base.items():
        cfg = api.set_config(cfg, k, v)
    return api.build(cfg)


@pytest.fixture(scope="module")
def coupled_run():
    from jaxsph.problems import mock_holt
    from jaxsph.solvers.coupling import run_coupled

    sim = _small()
    mon = mock_holt.Monitor(sim, [])
    r = run_coupled(sim, 6.0, 0.5, chunk_steps=1, callback=mon)
    return sim, r, mon


def test_coupled_mass_exact(coupled_run):
    sim, r, _ = coupled_run
    m_fe = float(np.sum(np.asarray(sim.tl.geom.mass)))
    m_he = float(np.sum(np.asarray(sim.ul.geom.mass)))
    assert abs(m_fe - 7.89 * math.pi * (1.5**2 - 1.0**2)) < 1e-12 * m_fe
    assert abs(m_he - 1.717 * math.pi * 1.0**2) < 1e-12 * m_he


def test_coupled_momentum_round_off(coupled_run):
    sim, r, _ = coupled_run
    m = np.asarray(sim.tl.geom.mass).sum()
    scale = m * np.max(np.abs(r.vr_tl))  # radial momentum magnitude of the case
    assert np.max(np.abs(r.vr_tl)) > 0.02  # the case was driven (> 200 m/s)
    assert np.max(np.abs(r.momentum)) < 1e-12 * scale


def test_coupled_energy(coupled_run):
    """Chemical + internal + kinetic (both solvers) + contact + interface
    potential: within 1 % of the chemical energy over the run (the UL
    solver's own p dV time-centring and the programmed burn leave ~0.5 %)."""
    _, r, _ = coupled_run
    assert np.max(np.abs(r.energy_error)) < 0.01
    # the case took a real share of the energy
    ke_case = r.energy_tl[-1, 0]
    assert ke_case > 0.05 * r.initial_energy


def test_no_leak_through_intact_wall(coupled_run):
    sim, r, mon = coupled_run
    assert mon.fracture_time is None  # no damage: the wall is intact
    assert mon.leaked_max == 0.0
    from jaxsph.problems.mock_holt import product_positions

    x_case = np.asarray(sim.tl.geom.X) + np.asarray(r.sim.tl.carry.state.u)
    x_ul = np.asarray(r.sim.ul.carry.state.x)
    r_ul = np.hypot(x_ul[:, 0], x_ul[:, 1]).max()
    r_case_in = np.hypot(x_case[:, 0], x_case[:, 1]).min()
    assert r_ul < r_case_in  # every product particle inside the iron's inner surface


def test_interface_pair_forces_antisymmetric(coupled_run):
    """Σ f_products + Σ f_case = 0 to round-off for the interface force alone."""
    import jax.numpy as jnp

    from jaxsph.solvers import coupling, ulsph
    from jaxsph.sph.linalg import det

    sim, r, _ = coupled_run
    c = r.sim.carry
    ul, tl = r.sim.ul, r.sim.tl
    st = c.ul.state
    rr = ulsph.rates(st, c.ul.nl, ul.params, ul.geom, ul.static)
    x_tl = tl.geom.X + c.tl.state.u
    V = tl.geom.V0[: tl.static.n] * det(c.tl.state.F)
    itf = coupling.interface_forces(st, rr.c, ul.params, ul.geom, ul.static, x_tl, c.tl.state.v, V,
                                    tl.geom.spacing[: tl.static.n], c.xl, r.sim.ip)
    tot = jnp.sum(itf.f_ul, 0) + jnp.sum(itf.f_tl, 0)
    mag = jnp.sum(jnp.abs(itf.f_ul))
    assert float(mag) > 0
    assert float(jnp.max(jnp.abs(tot))) < 1e-13 * float(mag)


def test_uncoupled_products_pass_the_case():
    """Control: with the interface off the products do not see the case (they
    run into it): the leak measure does detect a leak."""
    from jaxsph.problems import mock_holt
    from jaxsph.solvers.coupling import run_coupled

    sim = _small(**{"interface.enabled": False})
    mon = mock_holt.Monitor(sim, [])
    run_coupled(sim, 4.0, 0.5, chunk_steps=1, callback=mon)
    assert mon.leaked_max > 0.01
