"""Experiment design (calibration.design): the Fisher matrix from jacfwd
against central finite differences of the trace, and the inverse-Fisher
standard errors of a linear model against the closed form."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from calibration import design


def test_inverse_fisher_stderr_of_a_straight_line_is_the_closed_form():
    """y = a + b t with noise σ: stderr(b) = σ/√Σ(t − t̄)², stderr(a) =
    σ √(1/m + t̄²/Σ(t − t̄)²) (least squares); the Fisher matrix of the
    residuals from jacfwd and its inverse give the same to round-off."""
    t = np.linspace(0.5, 3.0, 37)
    sigma = 0.02

    def r(u):
        return u[0] + u[1] * jnp.asarray(t) - 1.0

    J = jax.jacfwd(r)(jnp.array([0.3, 0.1]))
    se = design.stderr_from_fisher(design.fisher(J, sigma))
    sxx = np.sum((t - t.mean()) ** 2)
    np.testing.assert_allclose(se, [sigma * np.sqrt(1 / len(t) + t.mean() ** 2 / sxx), sigma / np.sqrt(sxx)],
                               rtol=1e-12)


def test_combined_fisher_shares_the_first_two_parameters():
    """Two identical shots: the shared block doubles, each shift keeps its own."""
    F = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    C = design.combine([F, F])
    np.testing.assert_array_equal(C[:2, :2], 2 * F[:2, :2])
    np.testing.assert_array_equal(C[2:, 2:], np.diag([2.0, 2.0]))
    np.testing.assert_array_equal(C[:2, 2], F[:2, 2])
    np.testing.assert_array_equal(C[:2, 3], F[:2, 2])


@pytest.mark.slow  # one jacfwd compile and six forward runs of the model
def test_fisher_matches_central_differences_of_the_trace():
    """At 0.2 mm (nonlocal law, 304 m/s, the truth): F = JᵀJ/σ² from jacfwd
    against the same from central differences of the residuals (±1 % in
    log Σ and log D_crit, ±1 ns in the shift): relative Frobenius difference
    below 1 % (measured 0.07 %: the shift's entry dominates), and every entry
    of the (Σ, D_crit) block within 10 % (measured 5.3 %, 6.4 %, 7.4 %; the
    shift's diagonal 0.004 %).  AD is the larger throughout: the smooth
    model's trace is slightly rough in Σ and D_crit below 1 %, so the local
    derivative and the ±1 % slope differ (test_calibration_fit's gradient
    check finds the same at the loss)."""
    J, info, r_of_u = design.shot_jacobian(0.2, flyer__velocity=304.0)
    u0 = np.array([np.log(1.2), np.log(0.007), 0.0])
    f = jax.jit(r_of_u)
    cols = []
    for k, h in enumerate((0.01, 0.01, 0.001)):
        e = np.zeros(3)
        e[k] = h
        cols.append((np.asarray(f(jnp.asarray(u0 + e))) - np.asarray(f(jnp.asarray(u0 - e)))) / (2 * h))
    Jfd = np.stack(cols, 1)
    F, Ffd = design.fisher(J), design.fisher(Jfd)
    rel = np.linalg.norm(F - Ffd) / np.linalg.norm(F)
    print("F", F, "F_fd", Ffd, "rel", rel, "diag", np.diag(F) / np.diag(Ffd) - 1)
    assert rel < 0.01
    np.testing.assert_allclose(F[:2, :2], Ffd[:2, :2], rtol=0.10)
    assert F[2, 2] == pytest.approx(Ffd[2, 2], rel=1e-3)


def test_table_and_plot_of_a_design(tmp_path):
    """design.png and the printed table from a design dict (the command's outputs)."""
    rows = [{"velocity_m_s": v, "thickness_mm": th, "rel_stderr_spall_strength": 0.01 * v / 300,
             "rel_stderr_d_crit": 0.02, "corr_sigma_dcrit": -0.9, "samples": 1700}
            for th in (2.0, 5.0) for v in (200.0, 400.0)]
    d = {"grid": rows, "sigma_GPa": 0.01, "joint": {"velocities_m_s": [250.0, 400.0], "thickness_mm": 5.0,
                                                    "rel_stderr_spall_strength": 0.005, "rel_stderr_d_crit": 0.01,
                                                    "corr_sigma_dcrit": -0.95}}
    design.plot(d, str(tmp_path / "design.png"))
    assert (tmp_path / "design.png").stat().st_size > 0
    text = design.table(d)
    assert len(text.splitlines()) == 1 + len(rows) + 1 and "joint 250+400 m/s" in text
