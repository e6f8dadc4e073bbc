"""Programmed burn and detonation problems (theory §4 *Explosives*, §8;
thesis §4.7.1, §6.1)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import config as C
from jaxsph.materials.explosive import Detonation, lighting_times
from jaxsph.problems import detonation_1d


def test_lighting_times_are_distance_over_D():
    """Thesis §6.1 (TNT cube): t_L = t_det + distance/D.  For the 22 cm cube
    of 1 cm particles lit at its centre, every t_L equals |X - X_c|/D to
    1e-15 relative (round-off); with a second point lit later and a plane,
    the earliest arrival is taken (checked against numpy to 1e-15)."""
    D = 0.693
    g = np.arange(22) + 0.5
    X = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    det = Detonation.make(3, points=[(11.0, 11.0, 11.0)])
    t = np.asarray(lighting_times(jnp.asarray(X), D, det))
    exact = np.linalg.norm(X - 11.0, axis=1) / D
    assert np.max(np.abs(t - exact) / exact) < 1e-15
    det2 = Detonation.make(3, points=[(11.0, 11.0, 11.0), (0.0, 0.0, 0.0)], t_points=[0.0, 2.0],
                           planes=[((0.0, 0.0, 22.0), (0.0, 0.0, 2.0))], t_planes=[5.0])
    t2 = np.asarray(lighting_times(jnp.asarray(X), D, det2))
    ref = np.minimum.reduce([exact, 2.0 + np.linalg.norm(X, axis=1) / D, 5.0 + np.abs(X[:, 2] - 22.0) / D])
    assert np.max(np.abs(t2 - ref) / ref) < 1e-15


def _run(spacing, dtype="float64"):
    raw = C.defaults(detonation_1d.SCHEMA)
    for k, v in (("sph.spacing", spacing), ("column.length", "80 mm"), ("run.t_end", "8 us"), ("run.dtype", dtype)):
        raw = C.set_value(raw, detonation_1d.SCHEMA, k, v)
    res = C.resolve(raw, detonation_1d.SCHEMA)
    return detonation_1d.simulate(detonation_1d.build(res), res)[1]


def test_detonation_1d_cj_pressure_and_speed():
    """Comp B column lit at a rigid wall, 0.5 mm spacing, 8 µs (theory §8:
    D 0.798 cm/µs, P_CJ 29.5 GPa): front speed within 2 % of D (measured
    +0.2 %), the mean peak pressure over the second half of the run within
    8 % of P_CJ (measured 0.96; it still rises at 0.5 mm: 0.86 / 0.96 /
    1.03 at 1 / 0.5 / 0.25 mm, README), the stagnant pressure at the wall
    within 5 % of the JWL isentrope's (measured 7.78 vs 7.97 GPa), the
    pressure profile behind the front within 3 % RMS of P_CJ of the
    CJ + Taylor wave (measured 1.2 %)."""
    s = _run("0.5 mm")
    assert abs(s["front_speed_error"]) < 0.02
    assert s["peak_pressure_over_P_cj"] == pytest.approx(1.0, abs=0.08)
    assert s["stagnant_pressure_GPa"] == pytest.approx(s["stagnant_pressure_GPa_reference"], rel=0.05)
    assert s["profile_rms_error_over_P_cj"] < 0.03


def test_taylor_wave_reference_is_a_cj_simple_wave():
    """The reference itself: at the CJ point u + c = D within 2e-4 (the
    published JWL constants are consistent with D and P_CJ to 3–4 digits,
    tests/test_eos.py), p decreases monotonically to the stagnant state,
    and the polytropic estimate γ = ρ0 D²/P_CJ - 1 = 2.71 gives a stagnant
    pressure p_CJ ((γ+1)/(2γ))^{2γ/(γ-1)} ... within 15 % of the JWL one
    (different isentropes: a sanity check only)."""
    from jaxsph.materials import LIBRARY, make_material

    m = make_material("comp_b", LIBRARY["comp_b"])
    D, P, rho0 = float(m.eos.D_cj), float(m.eos.P_cj), float(m.rho0)
    V, p, u, c, xi = detonation_1d.taylor_wave(m.eos, rho0, D, P)
    assert xi[0] == pytest.approx(D, rel=2e-4)
    assert np.all(np.diff(p) < 0) and u[-1] == 0.0
    g = rho0 * D**2 / P - 1
    # polytropic: c_s = c_CJ - (γ-1)/2 u_CJ, p_s = P (c_s/c_CJ)^{2γ/(γ-1)}
    u_cj, c_cj = D / (g + 1), g * D / (g + 1)
    p_poly = P * ((c_cj - 0.5 * (g - 1) * u_cj) / c_cj) ** (2 * g / (g - 1))
    assert p[-1] == pytest.approx(p_poly, rel=0.15)


def test_detonation_1d_float32():
    """The same run in float32 at 1 mm: front speed within 2 % of D
    (measured −0.3 % in float64), the peak pressure within 20 % of P_CJ
    (measured 0.86 in float64 at this spacing)."""
    s = _run("1 mm", "float32")
    assert abs(s["front_speed_error"]) < 0.02
    assert s["peak_pressure_over_P_cj"] == pytest.approx(0.9, abs=0.1)


def test_spherical_cj_wave_reference():
    """The reference of the TNT cube (``tnt_cube.spherical_taylor_wave``,
    Taylor 1950 on the JWL isentrope of ``materials/data/tnt.toml``): it
    starts at P_CJ at ξ = D (the published constants give P_CJ to 2e-4), it
    falls monotonically, and as the geometry factor → 0 its stagnant state
    is the planar Taylor wave's (``detonation_1d.taylor_wave``) to 1e-3.
    Spherical: the core at 0.471 D with 0.201 P_CJ; 0.82 P_CJ at 0.99 D."""
    from jaxsph.materials import LIBRARY, make_material
    from jaxsph.problems import tnt_cube

    m = make_material("tnt", LIBRARY["tnt"])
    D, P, rho0 = float(m.eos.D_cj), float(m.eos.P_cj), float(m.rho0)
    assert (D, P) == pytest.approx((0.693, 0.21))  # 6930 m/s, 21 GPa
    xi, p = tnt_cube.spherical_taylor_wave(m.eos, rho0, D, P)
    assert p[-1] == pytest.approx(P, rel=2e-4) and xi[-1] == pytest.approx(D, rel=1e-12)
    assert np.all(np.diff(p) >= 0)
    assert xi[0] / D == pytest.approx(0.471, abs=2e-3) and p[0] / P == pytest.approx(0.201, abs=2e-3)
    assert np.interp(0.99 * D, xi, p) / P == pytest.approx(0.82, abs=0.01)
    xi0, p0 = tnt_cube.spherical_taylor_wave(m.eos, rho0, D, P, geom=1e-4)
    planar = detonation_1d.taylor_wave(m.eos, rho0, D, P)
    assert p0[0] == pytest.approx(planar[1][-1], rel=1e-3)


def test_tnt_cube_octant_1cm():
    """The thesis' TNT cube (§4.7.3: 22 cm, 1 cm particles, lit at the
    centre; TNT JWL set, D 6930 m/s, P_CJ 21 GPa), octant, 12 µs.  Lighting
    times = distance/D to round-off; front speed within 2 % of D (measured
    +0.6 %).  The pressure does NOT reach P_CJ, and a diverging detonation
    cannot at this resolution: P_CJ exists only at the front, the spherical
    CJ wave drops with an infinite slope behind it (0.49 P_CJ one spacing
    behind the front at D t = 8.4 spacings).  The peak is checked against
    that bound — within [0.85, 1.0] of it (measured 0.447 P_CJ, 0.93 of
    it) — and the profile between 0.5 and 0.8 D t against the wave: mean
    error below 0.12 P_CJ (measured +0.10; +0.06 at 0.5 cm; README)."""
    from jaxsph.problems import tnt_cube

    raw = C.defaults(tnt_cube.SCHEMA)
    res = C.resolve(raw, tnt_cube.SCHEMA)
    s = tnt_cube.simulate(tnt_cube.build(res), res)[1]
    assert s["lighting_time_max_rel_error"] < 1e-14
    assert s["front_speed_cm_per_us"] == pytest.approx(s["D_cm_per_us"], rel=0.02)
    ref = s["reference_pressure_one_spacing_behind_front_over_P_cj"]
    assert 0.85 * ref < s["peak_pressure_over_P_cj"] < ref
    assert abs(s["profile_mean_error_over_P_cj"]) < 0.12


def _disk_case(l, a=1.0, S=(-4.0, 0.0), D=0.8):
    """A 10 cm square of explosive at spacing ``l`` with an inert disk of
    radius ``a`` at the origin, lit at the point ``S``; and the closed-form
    shortest path round the disk (tangent, arc, tangent) where the disk
    hides the particle from ``S``."""
    g = np.arange(-5 + l / 2, 5, l)
    X = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    inert = np.linalg.norm(X, axis=1) < a
    S = np.asarray(S)
    s, p = np.linalg.norm(S), np.linalg.norm(X, axis=1)
    ang = np.arccos(np.clip((X @ S) / (s * np.maximum(p, 1e-300)), -1, 1))
    wrap = ang - np.arccos(a / s) - np.arccos(np.clip(a / np.maximum(p, a), -1, 1))
    straight = np.linalg.norm(X - S, axis=1)
    L = np.where(wrap > 0, np.sqrt(s * s - a * a) + np.sqrt(np.maximum(p * p - a * a, 0)) + a * wrap, straight)
    # distance from the disk's centre to the straight segment S -> X
    u = np.clip(((-S) @ (X - S).T) / np.maximum(straight**2, 1e-300), 0, 1)
    clearance = np.linalg.norm(S + u[:, None] * (X - S), axis=1)
    return X, inert, S, D, L, wrap > 0, straight, clearance


def test_shadowed_lighting_times_round_an_inert_disk():
    """Programmed burn with shadowing (``Detonation(shadow=True)``,
    ``materials/shadow.py``): a point-lit 10 cm square with an inert disk
    of 1 cm radius, 2 mm particles, against the closed-form shortest path
    round the disk (tangent, arc, tangent).  Particles whose straight line
    clears the disk by more than a spacing keep the straight-line time
    ``|X - S|/D`` to round-off (1e-12); in the shadow the time is within
    1.5 spacings (÷ D) of the geodesic's (measured: at most 1.14, mean 0.34;
    the burn front is 1.5 h ≈ 2 spacings wide) and 1.5 % on average
    (measured 0.95 %; 0.64 % at 1 mm), where the straight line would be up
    to 8 % early.  Without obstacles the times equal :func:`lighting_times`
    to 1e-12.  Through :func:`make_burn` the UL set's non-explosive particles
    are the obstacles."""
    from types import SimpleNamespace

    from jaxsph.materials.explosive import make_burn
    from jaxsph.materials.shadow import shadowed_lighting_times

    l = 0.2
    X, inert, S, D, L, shadow, straight, clearance = _disk_case(l)
    det = Detonation.make(2, points=[tuple(S)], shadow=True)
    t = shadowed_lighting_times(X, D, ~inert, l, np.asarray(det.points), np.asarray(det.t_points),
                                np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    assert np.all(np.isinf(t[inert])) and np.all(np.isfinite(t[~inert]))
    seen = ~inert & (clearance > 1.0 + l)
    np.testing.assert_allclose(t[seen], straight[seen] / D, rtol=1e-12)
    sh = ~inert & shadow & (np.linalg.norm(X, axis=1) > 1.0 + l)
    assert sh.sum() > 300
    err = t[sh] * D - L[sh]
    assert np.abs(err).max() < 1.5 * l, np.abs(err).max() / l
    assert np.mean(np.abs(err) / L[sh]) < 0.015
    early = (L[sh] - straight[sh]) / L[sh]
    assert early.max() > 0.07 and np.all(t[sh] * D >= straight[sh] * (1 - 1e-12))

    t_free = shadowed_lighting_times(X, D, np.ones(len(X), bool), l, np.asarray(det.points),
                                     np.asarray(det.t_points), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    np.testing.assert_allclose(t_free, np.asarray(lighting_times(jnp.asarray(X), D, det)), rtol=1e-12)

    mats = (SimpleNamespace(eos=SimpleNamespace(D_cj=D, P_cj=0.2), rho0=1.6), SimpleNamespace(eos=SimpleNamespace(),
                                                                                           rho0=7.8))
    burn = make_burn(X, 1.3 * l * np.ones(len(X)), mats, inert.astype(int), det, jnp.float64, spacing=l)
    tl = np.asarray(burn.t_light)
    np.testing.assert_allclose(tl[~inert], t[~inert], rtol=1e-12)
    assert np.all(np.isneginf(tl[inert]))
    plain = make_burn(X, 1.3 * l * np.ones(len(X)), mats, inert.astype(int), Detonation.make(2, points=[tuple(S)]),
                      jnp.float64)
    np.testing.assert_allclose(np.asarray(plain.t_light)[~inert], straight[~inert] / D, rtol=1e-12)


def test_shadowed_lighting_from_a_plane_round_an_inert_disk():
    """Shadowing from a plane source (x = −5 cm lit at 0, normal +x) past the
    inert disk of radius 1 cm at the origin, 2 mm particles: the closed-form
    path runs along the normal to the disk's top (or bottom), round the arc,
    then along the tangent to the particle.  Particles the plane sees keep
    ``(x + 5)/D`` to round-off; in the shadow within 1.5 spacings (÷ D)
    (measured: at most 0.96, mean 0.28) and 1.5 % on average (measured
    0.70 %), where the straight ray would be up to 5 % early."""
    from jaxsph.materials.shadow import shadowed_lighting_times

    l, a, D = 0.2, 1.0, 0.8
    g = np.arange(-5 + l / 2, 5, l)
    X = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    inert = np.linalg.norm(X, axis=1) < a
    t = shadowed_lighting_times(X, D, ~inert, l, np.zeros((0, 2)), np.zeros(0), [[-5.0, 0.0]], [[1.0, 0.0]], [0.0])
    p = np.linalg.norm(X, axis=1)
    th = np.arctan2(np.abs(X[:, 1]), X[:, 0])
    wrap = np.pi / 2 - (th + np.arccos(np.clip(a / np.maximum(p, a), -1, 1)))
    hidden = (wrap > 0) & (np.abs(X[:, 1]) < a) & (X[:, 0] > 0)
    L = np.where(hidden, 5.0 + a * wrap + np.sqrt(np.maximum(p * p - a * a, 0)), X[:, 0] + 5.0)
    seen = ~inert & ((np.abs(X[:, 1]) > a + l) | (X[:, 0] < -a - l))
    np.testing.assert_allclose(t[seen] * D, L[seen], rtol=1e-12)
    sh = hidden & (p > a + l)
    assert sh.sum() > 150
    err = t[sh] * D - L[sh]
    assert np.abs(err).max() < 1.5 * l and np.mean(np.abs(err) / L[sh]) < 0.015
    assert ((L[sh] - (X[sh, 0] + 5.0)) / L[sh]).max() > 0.04
