"""Calibration data and loss utilities: trace I/O and validation, the C¹
interpolant and trace loss, the Laplace covariance, the acoustic spall
estimate.  Fast (no SPH runs); float64 from conftest."""

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from calibration import acoustic, loss, traces, uncertainty
from calibration.traces import TraceError


def _pulse(t):
    """A smooth Panov-like record (GPa): rise at 1 µs, pull-back, reload."""
    return (0.9 / (1 + np.exp(-(t - 1.0) / 0.05)) * (1 - 0.25 * np.exp(-((t - 3.2) / 0.3) ** 2))
            / (1 + np.exp((t - 4.5) / 0.2)))


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(t, s, fmt="{:.9g},{:.9g}"):
    return "".join(fmt.format(a, b) + "\n" for a, b in zip(t, s))


T = np.linspace(0.0, 6.0, 61)
S = _pulse(T)


# --------------------------------------------------------------------------
# traces: reading, writing, validation
# --------------------------------------------------------------------------

def test_csv_round_trip_is_exact(tmp_path):
    p = tmp_path / "shot.csv"
    traces.write_trace_csv(p, T, S, {"shot": "Panov 2006", "t0_us": 0.5})
    tr = traces.load_trace(p)
    np.testing.assert_array_equal(tr.time_us, T)      # 17 digits: bit-exact
    np.testing.assert_array_equal(tr.stress_GPa, S)
    assert tr.meta == {"shot": "Panov 2006", "t0_us": "0.5"}
    assert tr.source.endswith("shot.csv:stress_GPa") and len(tr) == len(T)


@pytest.mark.parametrize("tcol, tfac, scol, sfac", [
    ("time_ns", 1e3, "stress_MPa", 1e3),
    ("time_s", 1e-6, "stress_kbar", 10.0),
    ("time (us)", 1.0, "stress [Pa]", 1e9),
])
def test_csv_units_are_converted(tmp_path, tcol, tfac, scol, sfac):
    p = _write(tmp_path, "u.csv", f"{tcol},{scol}\n" + _rows(T * tfac, S * sfac, "{:.17g},{:.17g}"))
    tr = traces.load_trace(p)
    np.testing.assert_allclose(tr.time_us, T, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tr.stress_GPa, S, rtol=1e-12, atol=1e-15)


def test_csv_unit_arguments(tmp_path):
    p = _write(tmp_path, "bare.csv", "time,stress\n" + _rows(T * 1e3, S))
    tr = traces.load_trace(p, time_unit="ns", stress_unit="GPa")
    np.testing.assert_allclose(tr.time_us, T, rtol=1e-9, atol=1e-12)
    with pytest.raises(TraceError, match="has no unit; name it time_us"):
        traces.load_trace(p)
    q = _write(tmp_path, "named.csv", "time_us,stress_GPa\n" + _rows(T, S))
    with pytest.raises(TraceError, match="says 'us' but time_unit='ns'"):
        traces.load_trace(q, time_unit="ns")
    with pytest.raises(TraceError, match="unknown stress unit 'psi'"):
        traces.load_trace(p, time_unit="us", stress_unit="psi")


def _bad(t=T, s=S, header="time_us,stress_GPa"):
    return f"# shot = bad\n{header}\n" + _rows(t, s)   # data start on line 3


_T_DUP = T.copy()
_T_DUP[6] = _T_DUP[5]
_S_NAN = S.copy()
_S_NAN[4] = np.nan


@pytest.mark.parametrize("text, words", [
    (_bad(header="a,b"), ["bad.csv, line 2", "no time column", "found ['a', 'b']",
                          "expected 'time_us'", "stress_GPa"]),
    (_bad(header="time_us,velocity_m/s"), ["no stress column", "found ['time_us', 'velocity_m/s']"]),
    (_bad(t=_T_DUP), ["bad.csv, line 9", "time not strictly increasing", "0.5 us then 0.5 us"]),
    (_bad(s=_S_NAN), ["bad.csv, line 7", "non-finite stress value nan"]),
    (_bad(s=S * 1e3), ["stress values up to", "looks like MPa or kbar, not GPa",
                       "stress_MPa/stress_kbar"]),
    (_bad(t=T * 1e3), ["time span 6000 µs", "looks like ns, not µs", "time_ns"]),
    (_bad(t=T * 1e-6), ["looks like s, not µs", "time_s"]),
    (_bad(t=T[:5], s=S[:5]), ["bad.csv: only 5 samples", "at least 10"]),
    ("time_us,stress_GPa\n" + _rows(T, S).replace("0.1,", "abc,", 1),
     ["line 3", "cannot read 'abc'", "'time_us'"]),
    ("time_us,stress_GPa\n" + _rows(T, S) + "7,1,2\n", [f"line {len(T) + 2}", "3 fields"]),
    ("# only comments\n", ["no header line"]),
])
def test_bad_csv_files_raise_clear_errors(tmp_path, text, words):
    p = _write(tmp_path, "bad.csv", text)
    with pytest.raises(TraceError) as err:
        traces.load_trace(p)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def _gauges_csv(tmp_path):
    """A gauges.csv exactly as jaxsph.output.writer.RunWriter writes it."""
    names = [("pmma_3", "GPa", S), ("pmma_1", "GPa", 1.1 * S), ("flyer_v", "m/s", 300 + 0 * S)]
    lines = ["time_us," + ",".join(f"{n}_{u}" for n, u, _ in names)]
    for k, t in enumerate(T):
        lines.append(f"{t:.6f}," + ",".join(f"{v[k]:.8g}" for _, _, v in names))
    return _write(tmp_path, "gauges.csv", "\n".join(lines) + "\n")


def test_gauges_csv_by_column(tmp_path):
    p = _gauges_csv(tmp_path)
    tr = traces.load_trace(p)                                 # default: pmma_3
    assert tr.source.endswith(":pmma_3_GPa")
    np.testing.assert_allclose(tr.stress_GPa, S, rtol=1e-7, atol=1e-9)  # 8 digits in the file
    for col in ("pmma_1", "pmma_1_GPa"):
        np.testing.assert_allclose(traces.load_trace(p, column=col).stress_GPa, 1.1 * S,
                                   rtol=1e-7, atol=1e-9)
    with pytest.raises(TraceError, match=r"no column 'pmma_9'.*stress columns there: "
                                         r"\['pmma_3_GPa', 'pmma_1_GPa'\]"):
        traces.load_trace(p, column="pmma_9")
    with pytest.raises(TraceError, match="has unit 'm/s', not a stress unit"):
        traces.load_trace(p, column="flyer_v")


def test_hdf5_plain_and_result_h5(tmp_path):
    p = tmp_path / "plain.h5"
    with h5py.File(p, "w") as f:
        f["time_us"] = T
        f["stress_MPa"] = S * 1e3
        f.attrs["shot"] = "Panov 2006"
    tr = traces.load_trace(p)
    np.testing.assert_allclose(tr.stress_GPa, S, rtol=1e-12, atol=1e-15)
    assert tr.meta == {"shot": "Panov 2006"} and tr.source.endswith(":stress_MPa")

    q = tmp_path / "result.h5"          # the layout of jaxsph.output.writer.RunWriter
    with h5py.File(q, "w") as f:
        f.attrs["jaxsph_version"] = "0.1.0"
        f.attrs["dim"] = 1
        f.create_dataset("time", data=T).attrs["units"] = "us"
        g = f.create_group("gauges")
        for name, fac in (("pmma_3", 1.0), ("pmma_1", 1.1)):
            ds = g.create_dataset(name, data=fac * S)
            ds.attrs["units"] = "GPa"
            ds.attrs["field"] = "stress_xx"
        v = g.create_dataset("flyer_v", data=300 + 0 * S)
        v.attrs["units"] = "m/s"
        f.create_dataset("energy", data=np.zeros((len(T), 5))).attrs["units"] = "Mbar*cm^3/cm^2"
    tr = traces.load_trace(q)
    np.testing.assert_array_equal(tr.stress_GPa, S)
    np.testing.assert_array_equal(tr.time_us, T)
    assert tr.meta == {"jaxsph_version": "0.1.0", "dim": 1}
    assert tr.source.endswith(":gauges/pmma_3")
    for col in ("pmma_1", "gauges/pmma_1"):
        np.testing.assert_allclose(traces.load_trace(q, column=col).stress_GPa, 1.1 * S, rtol=1e-15)
    with pytest.raises(TraceError, match="has unit 'm/s', not a stress unit"):
        traces.load_trace(q, column="flyer_v")

    r = tmp_path / "bad.h5"
    with h5py.File(r, "w") as f:
        f["time"] = T
        f["stress_GPa"] = np.where(np.arange(len(T)) == 7, np.inf, S)
    with pytest.raises(TraceError, match="'time' has no unit"):
        traces.load_trace(r)
    with pytest.raises(TraceError, match=r"bad.h5, sample 7 of 'stress_GPa': non-finite stress"):
        traces.load_trace(r, time_unit="us")


def test_write_trace_csv_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="equal length"):
        traces.write_trace_csv(tmp_path / "x.csv", T, S[:-1])
    with pytest.raises(ValueError, match="without '='"):
        traces.write_trace_csv(tmp_path / "x.csv", T, S, {"a=b": 1})
    with pytest.raises(ValueError, match="line breaks"):
        traces.write_trace_csv(tmp_path / "x.csv", T, S, {"note": "two\nlines"})


# --------------------------------------------------------------------------
# loss: interpolant, window, trace loss
# --------------------------------------------------------------------------

def test_cubic_hermite_exact_for_quadratics_and_clamped():
    tg = np.linspace(0.3, 2.3, 21)
    q = lambda t: 1.5 - 2.0 * t + 0.7 * t**2          # noqa: E731
    tq = np.concatenate([tg, np.linspace(0.3, 2.3, 997)])
    np.testing.assert_allclose(loss.cubic_hermite(tq, tg, q(tg)), q(tq), rtol=0, atol=1e-12)
    out = loss.cubic_hermite(np.array([-1.0, 0.3, 2.3, 9.0]), tg, q(tg))
    np.testing.assert_allclose(out, [q(0.3), q(0.3), q(2.3), q(2.3)], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="not uniform"):
        loss.cubic_hermite(0.5, tg**2, q(tg))


def test_cubic_hermite_is_c1_across_nodes():
    rng = np.random.default_rng(0)
    tg = np.linspace(0.0, 1.0, 11)
    y = rng.normal(size=11)
    d = jax.jit(jax.vmap(jax.grad(lambda t: loss.cubic_hermite(t, tg, y))))
    for node in tg[1:-1]:
        left, right = d(jnp.array([node - 1e-9, node + 1e-9]))
        # slope at a node (Catmull-Rom): (y[k+1] - y[k-1]) / (2 h); jump only O(1e-9 * y'')
        assert abs(left - right) <= 1e-6 * (1 + abs(left)), (node, left, right)
    k = 4
    assert abs(d(jnp.array([tg[k]]))[0] - (y[k + 1] - y[k - 1]) / (2 * 0.1)) < 1e-9
    # differentiable in the samples too (weights are the Hermite basis)
    gy = jax.grad(lambda yy: loss.cubic_hermite(0.45, tg, yy))(jnp.asarray(y))
    assert abs(float(jnp.sum(gy)) - 1.0) < 1e-12    # partition of unity


def test_default_window():
    t = np.linspace(0.0, 10.0, 1001)
    y = np.clip((t - 2.0) / 0.5, 0.0, 1.0) * 3.0      # 20 % of 3 GPa at t = 2.1 µs
    t0, t1 = loss.default_window(t, y)
    assert abs(float(t0) - 1.6) < 1e-12 and abs(float(t1) - 5.0) < 1e-12  # 2.1 - 0.5, 2.1 + 2.9
    t0, t1 = loss.default_window(t, y, frac=0.5, before_us=0.25, after_us=1.0)
    assert abs(float(t0) - 2.0) < 1e-12 and abs(float(t1) - 3.25) < 1e-12


def _model_and_measurement():
    tm = np.arange(0.0, 8.0, 0.01)                     # model output grid, µs
    ym = _pulse(tm)
    rng = np.random.default_rng(1)
    te = np.sort(rng.uniform(0.0, 7.0, 700))           # irregular measured times
    ye = _pulse(te + 0.3) + 0.01 * np.sin(7 * te)      # model time = meas time + 0.3
    return tm, ym, te, ye


@pytest.mark.parametrize("taper", [None, 0.05])
def test_trace_loss_gradient_in_shift_matches_finite_difference(taper):
    tm, ym, te, ye = _model_and_measurement()
    f = jax.jit(lambda s: loss.trace_loss(tm, ym, te, ye, s, window=(0.5, 4.0), taper=taper))
    for s in (0.22, 0.41):
        g = float(jax.grad(f)(s))
        h = 1e-6
        fd = (float(f(s + h)) - float(f(s - h))) / (2 * h)
        assert abs(g - fd) <= 1e-6 * abs(fd), (s, g, fd)
    # the minimum is at the true shift (to the 0.01 GPa perturbation's effect)
    ss = np.linspace(0.2, 0.4, 201)
    assert abs(ss[np.argmin([float(f(x)) for x in ss])] - 0.3) < 0.005


def test_trace_loss_zero_for_identical_traces_and_residuals_agree():
    tm, ym, te, ye = _model_and_measurement()
    assert float(loss.trace_loss(tm, ym, tm, ym, 0.0)) < 1e-28
    win = loss.default_window(te, ye)
    L = float(loss.trace_loss(tm, ym, te, ye, 0.27, window=win))
    r = loss.trace_residuals(tm, ym, te, ye, 0.27, window=win)
    assert abs(float(jnp.mean(r**2)) / np.max(np.abs(ye)) ** 2 - L) <= 1e-12 * L
    assert abs(float(loss.trace_loss(tm, ym, te, ye, 0.27, scale=2.0)) * 4.0
               - float(jnp.mean(r**2))) <= 1e-12 * L
    with pytest.raises(ValueError, match="holds no measured sample"):
        loss.trace_loss(tm, ym, te, ye, 0.0, window=(20.0, 21.0))


# --------------------------------------------------------------------------
# uncertainty: Laplace / Gauss-Newton covariance
# --------------------------------------------------------------------------

def test_laplace_reproduces_linear_least_squares_covariance():
    rng = np.random.default_rng(2)
    A = np.column_stack([np.ones(40), np.linspace(0, 1, 40), rng.normal(size=40)]) * [1.0, 1e3, 1e-2]
    y = A @ np.array([1.0, 2e-3, 30.0]) + 0.05 * rng.normal(size=40)
    x, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = A @ x - y
    cov_ref = (r @ r) / (40 - 3) * np.linalg.inv(A.T @ A)
    out = uncertainty.laplace(A, r, ["a", "b", "c"])
    np.testing.assert_allclose(out["cov"], cov_ref, rtol=1e-10, atol=0)
    np.testing.assert_allclose(out["stderr"], np.sqrt(np.diag(cov_ref)), rtol=1e-10)
    np.testing.assert_allclose(out["corr"], cov_ref / np.outer(*2 * [np.sqrt(np.diag(cov_ref))]),
                               rtol=0, atol=1e-10)
    assert not out["ill_conditioned"] and out["warning"] is None and out["dof"] == 37
    assert 1 <= out["cond"] < 1e3                       # column scaling removes the 1e5 unit spread


def test_laplace_flags_ill_conditioning():
    rng = np.random.default_rng(3)
    a = rng.normal(size=30)
    J = np.column_stack([a, a * (1 + 1e-9), rng.normal(size=30)])
    r = 0.1 * rng.normal(size=30)
    with pytest.warns(RuntimeWarning, match="ill-conditioned"):
        out = uncertainty.laplace(J, r)
    assert out["ill_conditioned"] and out["cond"] > 1e10 and np.all(np.isfinite(out["stderr"]))
    J[:, 2] = 0.0
    with pytest.warns(RuntimeWarning, match=r"no sensitivity to \['theta2'\]"):
        out = uncertainty.laplace(J, r)
    assert out["stderr"][2] == np.inf
    with pytest.raises(ValueError, match="need m > p"):
        uncertainty.laplace(J[:3], r[:3])


# --------------------------------------------------------------------------
# acoustic spall estimate
# --------------------------------------------------------------------------

CU = (8.924, 3.94)      # g/cm³, km/s (theory §8 OFHC Cu)
PMMA = (1.18, 2.18)     # g/cm³, km/s


def test_acoustic_spall_hand_computation():
    # by hand (SI): Z_Cu = 8924*3940 = 35 160 560, Z_w = 1180*2180 = 2 572 400 kg/(m² s);
    # Δu = 102.2 m/s: ½(Z_Cu+Z_w)Δu = 1.928154256e9 Pa, Z_w u_peak = 7.2953264e8 Pa
    # σ* = 1.198621616e9 Pa
    s = acoustic.spall_strength_acoustic(0.2836, 0.1814, *CU, *PMMA)
    assert abs(s - 1.198621616) < 1e-9
    zw = 1180 * 2180 / 1e9                             # GPa per (m/s)
    s_gauge = acoustic.spall_strength_from_window_stress(zw * 283.6, zw * 181.4, *CU, *PMMA)
    assert abs(s_gauge - 1.198621616) < 1e-9
    # free surface (no window): Kanel's ½ ρ0 c Δu_fs
    assert abs(acoustic.spall_strength_acoustic(0.3, 0.2, *CU, 0.0, 0.0)
               - 0.5 * 8924 * 3940 * 100 / 1e9) < 1e-12
    with pytest.raises(ValueError, match="km/s"):
        acoustic.spall_strength_acoustic(283.6, 181.4, *CU, *PMMA)   # m/s by mistake


def test_acoustic_spall_recovers_the_cutoff_of_an_acoustic_simulation():
    """Exact-characteristic (Godunov, Courant 1 in Cu) 1-D run: 10 mm Cu on
    PMMA, a 5.35 GPa pulse with a 2 µs linear release, and fracture when the
    tension reaches σ*; the estimate from the interface record recovers σ*
    within 2 % (discrete fracture instant), while ½(Z_Cu+Z_w)Δu alone is high
    by the peak window stress."""
    dx = 0.02                                          # mm
    rho = np.r_[np.full(500, CU[0]), np.full(200, PMMA[0])]
    c = np.r_[np.full(500, CU[1]), np.full(200, PMMA[1])]
    Z, K, n_cu, dt = rho * c, rho * c * c, 500, dx / CU[1]   # GPa/(km/s), GPa, -, µs
    for s_star in (0.8, 1.2):
        u, sig, void = np.zeros(700), np.zeros(700), np.zeros(700, bool)
        t, ui = 0.0, []
        while t < 4.6:
            a, b = u[:-1] + sig[:-1] / Z[:-1], u[1:] - sig[1:] / Z[1:]
            sf = (a - b) / (1 / Z[:-1] + 1 / Z[1:])
            uf = a - sf / Z[:-1]
            uf = np.where(void[1:], a, np.where(void[:-1], b, uf))
            sf = np.where(void[1:] | void[:-1], 0.0, sf)
            sb = 5.35 * min(1.0, max(0.0, 1 - (t - 1.0) / 2.0))
            s_all = np.r_[sb, sf, 0.0]
            u_all = np.r_[u[0] + (sb - sig[0]) / Z[0], uf, u[-1] + sig[-1] / Z[-1]]
            u = u - np.diff(s_all) / (rho * dx) * dt
            sig = sig - K * np.diff(u_all) / dx * dt
            void |= (sig < -s_star) & (np.arange(700) < n_cu)
            u[void], sig[void] = 0.0, 0.0
            t += dt
            ui.append((t, uf[n_cu - 1]))
        tt, uu = np.array(ui).T
        u_peak, u_min = uu.max(), uu[(tt > 3.4) & (tt < 4.3)].min()
        est = acoustic.spall_strength_acoustic(u_peak, u_min, *CU, *PMMA)
        assert abs(est - s_star) < 0.02 * s_star, (s_star, est)
        naive = 0.5 * (Z[0] + Z[-1]) * (u_peak - u_min)
        assert abs(naive - est - Z[-1] * u_peak) < 1e-9
