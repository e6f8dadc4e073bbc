"""Johnson–Cook and Steinberg–Guinan strength (issue #12 item 1; theory §4,
thesis §4.2–4.3): closed forms, limits, melt, the radial return's
consistency, parameter gradients, and a 1-D SPH run of each."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import builder, materials
from jaxsph.builder import Body
from jaxsph.materials import library
from jaxsph.materials.plasticity import radial_return
from jaxsph.materials.point import MaterialPoint
from jaxsph.materials.strength import JohnsonCook, SteinbergGuinan
from jaxsph.sph.linalg import von_mises
from jaxsph.time.driver import run

MPa, GPa = 1e-5, 1e-2  # -> Mbar


def _model(name, dtype=jnp.float64):
    return materials.make_material(name, library.LIBRARY[name], dtype).strength


def _pt(eps_p, rate=0.0, T=300.0, p=0.0, J=1.0, dtype=jnp.float64):
    a = lambda v: jnp.asarray(np.broadcast_to(v, np.shape(eps_p)), dtype)  # noqa: E731
    return MaterialPoint(eps_p=a(eps_p), rate=a(rate), J=a(J), E=a(0.0), p=a(p), history={"temperature": a(T)})


# ---- Johnson–Cook -----------------------------------------------------------------

def _jc_closed(eps, rate_per_s, T, A=90.0, B=292.0, n=0.31, C=0.025, m=1.09, Tm=1356.0, Tr=300.0):
    """JC 1983 in MPa, ε̇_0 = 1/s, with the clamps of the model's docstring."""
    rs = max(rate_per_s / 1.0, 1.0)
    Ts = min(max((T - Tr) / (Tm - Tr), 0.0), 1.0)
    return 0.0 if T >= Tm else (A + B * eps**n) * (1 + C * np.log(rs)) * (1 - Ts**m)


@pytest.mark.parametrize("eps, rate_per_s, T", [
    (0.0, 0.0, 300.0), (0.05, 1e3, 300.0), (0.3, 1e5, 600.0), (1.2, 0.5, 900.0), (0.1, 1e4, 250.0)])
def test_jc_flow_stress_matches_closed_form(eps, rate_per_s, T):
    """``σ_y`` of ofhc_copper_jc (Johnson & Cook 1983 Table 1) against the
    closed form of theory §4 with ε̇* = max(ε̇/ε̇_0, 1) and T* clipped to [0, 1]
    (T = 250 K and ε̇ = 0.5/s exercise the clamps), float64, rtol 1e-13."""
    jc = _model("ofhc_copper_jc")
    got = float(jc.flow_stress(_pt([eps], rate_per_s * 1e-6, T))[0])
    np.testing.assert_allclose(got, _jc_closed(eps, rate_per_s, T) * MPa, rtol=1e-13)


def test_jc_limits_and_melt():
    """Known limits (theory §4): at ε̇* = 1 and T* = 0, σ_y = A + B ε^n
    (rtol 1e-14); at and above T_m = 1356 K, σ_y = 0 exactly; G is the
    constant ``G`` (48.4 GPa, thesis Table 8.1-1)."""
    jc = _model("ofhc_copper_jc")
    eps = np.array([0.0, 1e-6, 0.1, 0.5, 2.0])
    got = np.asarray(jc.flow_stress(_pt(eps, 1e-6, 300.0)))
    np.testing.assert_allclose(got, (90.0 + 292.0 * eps**0.31) * MPa, rtol=1e-14)
    melt = np.asarray(jc.flow_stress(_pt([0.1, 0.1], 1e-3, [1356.0, 2000.0])))
    assert np.all(melt == 0.0)
    np.testing.assert_allclose(np.asarray(jc.shear_modulus(_pt([0.1], 0.0, 900.0))), 48.4 * GPa, rtol=1e-15)


def test_jc_gradient_is_finite_at_zero_plastic_strain():
    """ε_p^n with n = 0.31 has an infinite slope at 0; the model masks it, so
    ``jax.grad`` of σ_y at ε_p = 0 in ε_p, n and m is finite (zero in ε_p and
    n: ε^n ≡ 0 there), at T = T_r (T*^m also masked)."""
    jc = _model("ofhc_copper_jc")

    def sy(model, e):
        return model.flow_stress(_pt([0.0], 0.0, 300.0).with_plastic(jnp.array([e]), jnp.zeros(1)))[0]

    d_eps = jax.grad(sy, argnums=1)(jc, 0.0)
    d_model = jax.grad(sy)(jc, 0.0)
    assert float(d_eps) == 0.0 and float(d_model.n) == 0.0 and np.isfinite(float(d_model.m))
    np.testing.assert_allclose(float(d_model.A), 1.0, rtol=1e-15)  # ∂σ_y/∂A = 1 at ε̇* = 1, T* = 0


# ---- Steinberg–Guinan ---------------------------------------------------------------

_SG_CU = dict(G0=47.7 * GPa, Y0=120.0 * MPa, Ymax=640.0 * MPa, beta=36.0, n=0.45, dGdp=1.35, dGdT=-17.98 * MPa,
              dYdp=3.396e-3, Tm0=1790.0, a=1.5, g0=2.02, f=-0.001)


def _sg_closed(eps, p, J, T, c=_SG_CU):
    """Steinberg et al. 1980 / DYNA3D material 11 (thesis §4.3), written out
    independently of the model: returns (G, Y) in Mbar."""
    eta = 1.0 / J
    Tm = c["Tm0"] * np.exp(2 * c["a"] * (1 - 1 / eta)) * eta ** (2 * (c["g0"] - c["a"] - 1 / 3))
    if T >= Tm:
        return 0.0, 0.0
    e = np.exp(c["f"] * T / (Tm - T))
    pp = max(p, 0.0)
    G = c["G0"] * (1 + c["dGdp"] / c["G0"] * pp * eta ** (-1 / 3) + c["dGdT"] / c["G0"] * (T - 300)) * e
    Y = min(c["Y0"] * (1 + c["beta"] * eps) ** c["n"], c["Ymax"]) * (
        1 + c["dYdp"] / c["Y0"] * pp * eta ** (-1 / 3) + c["dGdT"] / c["G0"] * (T - 300)) * e
    return G, Y


@pytest.mark.parametrize("eps, p, J, T", [
    (0.0, 0.0, 1.0, 300.0), (0.1, 0.3, 0.85, 700.0), (0.5, 1.0, 0.7, 1500.0), (3.0, 0.05, 0.97, 400.0),
    (0.2, -0.01, 1.02, 500.0)])
def test_sg_matches_closed_form(eps, p, J, T):
    """G and Y of ofhc_copper_sg (Steinberg 1996 Cu) against the closed form
    (melt curve, Y_max cap at ε = 3, energy factor f = -0.001, p clipped at 0
    in tension), float64, rtol 1e-13; p in Mbar."""
    sg = _model("ofhc_copper_sg")
    pt = _pt([eps], 0.0, T, p, J)
    G, Y = _sg_closed(eps, p, J, T)
    np.testing.assert_allclose(float(sg.shear_modulus(pt)[0]), G, rtol=1e-13)
    np.testing.assert_allclose(float(sg.flow_stress(pt)[0]), Y, rtol=1e-13)


def test_sg_reference_state_and_melt():
    """With f = 0 (the original model), p = 0, J = 1, T = 300 K: G = G0 and
    Y = Y0 (1 + β ε)^n (rtol 1e-14; capped at Y_max = 640 MPa for large ε).
    The melt temperature at J = 1 is T_m0 = 1790 K; at and above it (also
    at J = 0.8, where T_m(η) is higher) G = Y = 0 exactly; just below it
    with f = -0.001 the energy factor exp(f T/(T_m - T)) has already
    softened Y below 1 % of the f = 0 value (T_m - T = 0.1 K)."""
    sg0 = eqx.tree_at(lambda m: m.f, _model("ofhc_copper_sg"), jnp.asarray(0.0))
    eps = np.array([0.0, 0.01, 0.2, 10.0])
    pt = _pt(eps)
    np.testing.assert_allclose(np.asarray(sg0.shear_modulus(pt)), 47.7 * GPa, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(sg0.flow_stress(pt)),
                               np.minimum(120.0 * (1 + 36.0 * eps) ** 0.45, 640.0) * MPa, rtol=1e-14)
    sg = _model("ofhc_copper_sg")
    np.testing.assert_allclose(float(sg.melt_temperature(jnp.ones(1))[0]), 1790.0, rtol=1e-15)
    Tm08 = float(sg.melt_temperature(jnp.full(1, 0.8))[0])
    assert Tm08 > 1790.0
    hot = _pt([0.1, 0.1, 0.1], 0.0, [1790.0, 2500.0, Tm08], 0.0, [1.0, 1.0, 0.8])
    assert np.all(np.asarray(sg.flow_stress(hot)) == 0.0) and np.all(np.asarray(sg.shear_modulus(hot)) == 0.0)
    near = _pt([0.1], 0.0, 1789.9)
    assert 0.0 < float(sg.flow_stress(near)[0]) < 0.01 * float(sg0.flow_stress(near)[0])


def test_sg_rejects_positive_energy_factor():
    """from_config validates: f > 0 would grow without bound at the melt."""
    cfg = dict(library.LIBRARY["ofhc_copper_sg"], sg_f=0.01)
    with pytest.raises(ValueError, match="sg_f"):
        materials.make_material("cu", cfg)
    with pytest.raises(ValueError, match="jc_T_room < jc_T_melt"):
        materials.make_material("cu", dict(library.LIBRARY["ofhc_copper_jc"], jc_T_melt=200.0))


# ---- the radial return --------------------------------------------------------------

def _return(model, dtype, dt=1e-3):
    """A 1-D (uniaxial strain) trial stress 1.05–20× past yield, from ε_p = 0
    and from hardened states, at 300–1000 K and 0–0.5 Mbar."""
    eps = np.array([0.0, 0.0, 0.02, 0.3, 1.0, 0.0])
    T = np.array([300.0, 600.0, 300.0, 900.0, 450.0, 1000.0])
    p = np.array([0.0, 0.1, 0.5, 0.02, 0.0, 0.05])
    pt = _pt(eps, 0.0, T, p, 0.95, dtype)
    y0 = model.flow_stress(pt)
    s_xx = jnp.asarray(np.array([1.05, 1.5, 3.0, 8.0, 1.2, 20.0]), dtype) * y0 / 1.5  # σ_eq = 1.5 |s_xx|
    s_trial = s_xx[:, None, None]
    s, eps1, dep = radial_return(model, s_trial, pt, jnp.asarray(dt, dtype))
    return model, s_trial, pt, s, dep, dt


@pytest.mark.parametrize("name", ["ofhc_copper_jc", "ofhc_copper_sg"])
@pytest.mark.parametrize("dtype, rtol", [(jnp.float64, 1e-10), (jnp.float32, 5e-6)])
def test_return_is_consistent(name, dtype, rtol):
    """Radial return (thesis §4.1) with the model's Newton steps: the
    consistency condition σ_eq,trial - 3GΔε_p = σ_y(ε_p + Δε_p, Δε_p/Δt)
    holds to rtol (1e-10 float64; 5e-6 float32, ~40 ulp of the
    cancellation σ_eq,trial - 3GΔε_p) and the returned σ_eq lies on that
    yield surface; JC's rate term is live (Δε_p/Δt ≫ ε̇_0)."""
    model, s_trial, pt, s, dep, dt = _return(_model(name, dtype), dtype)
    assert np.all(np.asarray(dep) > 0)
    y1 = model.flow_stress(pt.with_plastic(pt.eps_p + dep, dep / dt))
    G = model.shear_modulus(pt)
    resid = von_mises(s_trial) - 3.0 * G * dep - y1
    np.testing.assert_array_less(np.abs(np.asarray(resid / y1)), rtol)
    np.testing.assert_allclose(np.asarray(von_mises(s)), np.asarray(y1), rtol=rtol)
    if name.endswith("jc"):  # every return above ε̇_0, most far above it
        rate = np.asarray(dep / dt) / float(model.rate0)
        assert rate.min() > 1.0 and np.median(rate) > 1e3


# ---- gradients ------------------------------------------------------------------

@pytest.mark.parametrize("name, field", [("ofhc_copper_jc", "C"), ("ofhc_copper_jc", "B"),
                                         ("ofhc_copper_sg", "beta"), ("ofhc_copper_sg", "G0")])
def test_returned_stress_gradient_matches_finite_differences(name, field):
    """The derivative of the returned von Mises stresses (through the Newton
    iterations of the return) with respect to a model parameter matches a
    central difference (step 1e-5 relative), float64, rtol 1e-6. The trial
    stress is held fixed (it is built from the unperturbed model)."""
    model = _model(name)
    _, s_trial, pt, _, _, dt = _return(model, jnp.float64)

    def loss(val):
        m = eqx.tree_at(lambda mm: getattr(mm, field), model, val)
        s, _, _ = radial_return(m, s_trial, pt, jnp.asarray(dt))
        return jnp.sum(von_mises(s))

    x0 = getattr(model, field)
    g = float(jax.grad(loss)(x0))
    h = 1e-5 * abs(float(x0))
    fd = (float(loss(x0 + h)) - float(loss(x0 - h))) / (2 * h)
    assert g != 0.0
    np.testing.assert_allclose(g, fd, rtol=1e-6)


# ---- 1-D SPH ------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["ofhc_copper_jc", "ofhc_copper_sg", "armco_iron"])
def test_bar_into_wall_runs_and_heats(name):
    """Each library entry builds through make_material and drives a 1-D bar
    (20 particles, 0.1 mm) into a wall at 300 m/s for 0.5 µs (the setting of
    tests/test_architecture.py): no NaN, the bar flows (ε_p > 1e-3) and the
    mean temperature the bar carries rises above T0 = 300 K by more than
    1 K (plastic work and shock heating, materials/thermal.py)."""
    mat = materials.make_material(name, library.LIBRARY[name])
    dx = 0.01
    X = builder.lattice_block([0.0], [0.2], dx, 1)
    sim = builder.assemble([Body("bar", X, dx, 0, (-0.03,))], (mat,), dim=1, walls=[([0.0], [1.0])])
    assert set(sim.state.history) == {"temperature"}
    st = run(sim, 0.5, 0.5).sim.carry.state
    T, eps_p = np.asarray(st.history["temperature"]), np.asarray(st.eps_p)
    assert np.all(np.isfinite(T)) and np.all(np.isfinite(np.asarray(st.s))) and np.all(np.isfinite(eps_p))
    assert eps_p.max() > 1e-3
    assert T.mean() > 301.0
