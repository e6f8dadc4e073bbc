"""Mock–Holt 2-D at a coarse resolution (issue #13 part 2): wall velocity
against the Gurney estimate, no numerical fracture without damage, fragments
with damage."""

import numpy as np
import pytest

from jaxsph import api
from jaxsph.problems import mock_holt

COARSE = 4.0  # mm: 5 particles through the wall, 9 rings in the charge


def _run(damage, t_end):
    cfg = api.config_for("mock-holt")
    for k, v in {"sph.spacing": COARSE, "run.t_end": t_end, "run.output_dt": 0.5, "damage.model": damage}.items():
        cfg = api.set_config(cfg, k, v)
    sim = api.build(cfg)
    r, s = mock_holt.simulate(sim, sim.meta["resolved"], out=None)
    return r, s


@pytest.fixture(scope="module")
def no_damage():
    return _run("none", 60.0)


def test_gurney_wall_velocity(no_damage):
    """Gurney (cylinder): √(2E) (M/C + ½)^(-½), √(2E) = 2.68–2.77 mm/µs
    (Kennedy 1970), M/C = 5.74 here: 1.07–1.11 km/s.  Tolerance: the band
    widened by 10 % each way (0.97–1.22 km/s).  Measured with the problem's
    hourglass control (``sph.hourglass = 1``): 995 m/s at 4 mm, 1003 m/s at
    2 mm, 1002 m/s at 1 mm (without it 1014 / 1009 / 1004; 60 µs, still
    rising slowly; the iron's internal
    energy, shock heating and plastic work, ~4 % of the chemical energy, is
    not in Gurney's balance)."""
    r, s = no_damage
    assert s["error"] is None
    lo, hi = s["gurney_m_s"]
    assert 0.9 * lo < s["wall_velocity_m_s"] < 1.1 * hi, (s["wall_velocity_m_s"], lo, hi)


def test_no_damage_one_fragment_no_leak(no_damage):
    r, s = no_damage
    assert s["n_fragments"] == 1
    assert s["fracture_time_us"] is None
    assert s["products_leaked_fraction"] == 0.0
    assert abs(s["energy_error_max"]) < 0.02
    assert s["momentum_max_rel"] < 1e-12
    assert abs(s["total_mass_g"] - 449.8) < 0.5  # 7.89 π (5.715² − 3.81²) g/cm


@pytest.mark.xdist_group("mock_holt_damage")  # notebook 05 runs next on this worker (tests/test_notebooks.py)
def test_damage_fragments():
    """With damage: a through-wall crack, pieces, and the energy balance
    (chemical + internal + kinetic + contact + interface + damage work)
    within 1.5 % over the run (measured: at most 0.87 %, as in the run
    without damage).  The booked damage work is −1.6 % of the initial
    energy in this run (−5.9 % without the problem's hourglass control,
    whose zero-energy mode crushed weakly held particles): the assert on it
    (> 1 %) checks that the closure within 1.5 % is not that of a small
    term (it is negative: the weight changes compress loaded particles)."""
    r, s = _run("cochran-banner", 60.0)
    assert s["error"] is None
    assert s["fracture_time_us"] is not None
    assert s["n_fragments_10plus"] >= 2
    assert s["energy_error_max"] < 0.015, s["energy_error_max"]
    damage_work = r.energy_tl[:, 5] / abs(r.initial_energy)
    assert np.abs(damage_work).max() > 0.01, damage_work.min()
    assert abs(sum(s["fragment_masses_g"]) - s["total_mass_g"]) < 1e-9 * s["total_mass_g"] or s["n_fragments"] > 200


def _polar_ring(n_rings=5, n_theta=72, reach=1.6):
    """A polar lattice (radii 10..14, 72 per ring) and its bonds within
    ``reach`` spacings, as the padded ``nbr, mask`` of the solver."""
    from scipy.spatial import cKDTree

    r = 10.0 + np.arange(n_rings)
    th = (np.arange(n_theta) + 0.5) * 2 * np.pi / n_theta - np.pi
    R, T = np.meshgrid(r, th, indexing="ij")
    X = np.stack([(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel()], 1)
    pairs = cKDTree(X).query_ball_point(X, reach)
    K = max(len(p) for p in pairs)
    nbr = np.tile(np.arange(len(X))[:, None], (1, K))
    mask = np.zeros_like(nbr, bool)
    for i, p in enumerate(pairs):
        p = [j for j in p if j != i]
        nbr[i, : len(p)], mask[i, : len(p)] = p, True
    return X, nbr, mask


def _cut(X, nbr, mask, pieces):
    """``D = 1`` on every bond that crosses one of the cut segments
    ``pieces = [(p0, p1), ...]`` (straight lines in the plane)."""
    D = np.zeros(nbr.shape)

    def crosses(a, b, c, d):
        o = lambda p, q, s: np.sign((q[..., 0] - p[..., 0]) * (s[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (s[..., 0] - p[..., 0]))  # noqa: E731
        return (o(a, b, c) != o(a, b, d)) & (o(c, d, a) != o(c, d, b))

    A, B = X[:, None, :], X[nbr]
    for c, d in pieces:
        c, d = np.broadcast_to(np.asarray(c, float), A.shape), np.broadcast_to(np.asarray(d, float), A.shape)
        D[mask & crosses(A, B, c, d)] = 1.0
    return D


def test_through_wall_crack_topology():
    """``ring_closed`` (the through-wall crack of ``summary.json``) against
    cuts whose answer is known: the intact ring is closed; a radial cut
    through the whole wall opens it, also across the angle's branch cut at
    θ = ±π; a cut through half the wall does not; a stepped crack (radial
    through the inner half at θ = 0, along the radius 11.5 (between the rings) to θ = 0.3, radial
    through the outer half) opens it although every radial line still
    crosses intact bonds (``crack_coverage`` > 0 everywhere)."""
    X, nbr, mask = _polar_ring()
    D0 = np.zeros(nbr.shape)
    assert mock_holt.ring_closed(X, nbr, mask, D0)
    pol = lambda r, t: (r * np.cos(t), r * np.sin(t))  # noqa: E731
    radial = _cut(X, nbr, mask, [(pol(9, 0.0), pol(15, 0.0))])
    assert not mock_holt.ring_closed(X, nbr, mask, radial)
    branch = _cut(X, nbr, mask, [(pol(9, np.pi), pol(15, np.pi))])
    assert not mock_holt.ring_closed(X, nbr, mask, branch)
    half = _cut(X, nbr, mask, [(pol(9, 0.0), pol(11.5, 0.0))])
    assert mock_holt.ring_closed(X, nbr, mask, half)
    arc = [(pol(11.5, a), pol(11.5, b)) for a, b in zip(np.linspace(0, 0.3, 7)[:-1], np.linspace(0, 0.3, 7)[1:])]
    stepped = _cut(X, nbr, mask, [(pol(9, 0.0), pol(11.5, 0.0))] + arc + [(pol(11.5, 0.3), pol(15, 0.3))])
    assert mock_holt.crack_coverage(X, nbr, mask, stepped, 4 * 72).min() > 0
    assert not mock_holt.ring_closed(X, nbr, mask, stepped)


def _sector_run(sector, t_end=8.0):
    cfg = api.config_for("mock-holt")
    for k, v in {"sph.spacing": 6.0, "run.t_end": t_end, "run.output_dt": 0.5, "damage.model": "none",
                 "mock.packing": "radial4", "mock.sector": sector}.items():
        cfg = api.set_config(cfg, k, v)
    sim = api.build(cfg)
    return mock_holt.simulate(sim, sim.meta["resolved"], out=None)


def _ray_cut(Xe, nbr, mask, thetas):
    """``D [N, K]``: 1 on every bond whose segment crosses one of the rays
    from the axis at the angles ``thetas`` (reference positions ``Xe`` of
    the extended particles, ghosts included)."""
    a, b = Xe[: nbr.shape[0], None, :2], Xe[nbr][..., :2]
    D = np.zeros(nbr.shape)
    for t in thetas:
        d = np.array([np.cos(t), np.sin(t)])
        sa = a[..., 0] * d[1] - a[..., 1] * d[0]
        sb = b[..., 0] * d[1] - b[..., 1] * d[0]
        hit = (np.sign(sa) != np.sign(sb)) & (np.sum(0.5 * (a + b) * d, axis=-1) > 0)
        D[hit & mask] = 1.0
    return D


def test_quarter_sector_equals_full_ring():
    """``mock.sector = quarter`` (x > 0, y > 0 between the mirror planes
    x = 0, y = 0; the case mirrored for the interface too) against the full
    ring of the same packing (``radial4``, symmetric under both mirrors): the
    solution of the full run is mirror-symmetric, so the two must agree to
    round-off.  6 mm, 8 µs (the wall is driven from ≈ 4.8 µs), no damage:
    the wall-velocity history to 1e-9 relative, the energy error to 1e-12,
    the masses (the quarter's × 4) to 1e-12.  Then the measures of the
    unfolded quarter (:func:`mock_holt.unfold`, a :class:`mock_holt.Ring`)
    against the full ring's, for cuts given as rays from the axis: one ray
    at 40° in the quarter is four
    in the full ring (four equal pieces); the plane x = 0 (the quarter's bonds
    to its mirror ghosts across it) is the rays at 90° and 270° (two pieces)."""
    rf, sf = _sector_run("full")
    rq, sq = _sector_run("quarter")
    assert sf["error"] is None and sq["error"] is None
    assert sq["n_case"] * 4 == sf["n_case"] and sq["n_products"] * 4 == sf["n_products"]
    np.testing.assert_allclose(rq.vr_tl, rf.vr_tl, rtol=0, atol=1e-9 * np.max(np.abs(rf.vr_tl)))
    assert np.max(rf.vr_tl) * 1e4 > 50.0  # the wall is moving (m/s)
    np.testing.assert_allclose(rq.energy_error, rf.energy_error, rtol=0, atol=1e-12)
    assert abs(sq["total_mass_g"] - sf["total_mass_g"]) < 1e-12 * sf["total_mass_g"]
    assert abs(sq["products_mass_g"] - sf["products_mass_g"]) < 1e-12 * sf["products_mass_g"]

    def ext(sim):
        g, n = sim.tl.geom, sim.tl.static.n
        X = np.asarray(g.X)[:n]
        src = np.asarray(g.ghost_src)
        return X, np.concatenate([X, X[src] * np.asarray(g.ghost_sign) + np.asarray(g.ghost_offset)]), g, n

    Xf, Xfe, gf, nf = ext(rf.sim)
    Xq, Xqe, gq, nq = ext(rq.sim)
    nbf, mkf = np.asarray(gf.nbr), np.asarray(gf.mask)
    nbq, mkq = np.asarray(gq.nbr), np.asarray(gq.mask)
    from jaxsph.damage.fragments import find_fragments

    def measures_full(D):
        fr = find_fragments(nbf, mkf, D, np.zeros(0, int), np.asarray(gf.mass), np.zeros((nf, 2)), n_real=nf)
        return mock_holt.ring_closed(Xf, nbf, mkf, D), np.sort(fr.mass)

    ring = mock_holt.unfold(gq, nq)

    def measures_quarter(D):
        fr = ring.fragments(D, np.asarray(gq.mass), np.zeros((nq, 2)))
        return ring.closed(D), np.sort(fr.mass)

    t = np.deg2rad(40.0)
    cases = [([], []), ([t, np.pi - t, np.pi + t, -t], [t]), ([np.pi / 2, 3 * np.pi / 2], "plane x")]
    for rays_full, rays_q in cases:
        Df = _ray_cut(Xfe, nbf, mkf, rays_full)
        if rays_q == "plane x":
            Dq = np.where(mkq & (nbq >= nq) & (Xqe[nbq][..., 0] < 0), 1.0, 0.0)
        else:
            Dq = _ray_cut(Xqe, nbq, mkq, rays_q)
        (cf, mf), (cq, mq) = measures_full(Df), measures_quarter(Dq)
        assert cf == cq == (len(rays_full) == 0), (rays_full, cf, cq)
        assert len(mf) == len(mq) == max(1, len(rays_full)), (len(mf), len(mq))
        np.testing.assert_allclose(mq, mf, rtol=1e-12)
