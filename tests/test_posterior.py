"""NUTS posterior (calibration.posterior): a linear-Gaussian problem with a
closed-form posterior, and one tiny run of the real model end to end."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import digamma, polygamma

from calibration import posterior, shots


class LinearFit:
    """A Fit-like problem: residuals ``A θ − y`` linear in θ = (a, b)."""

    names = ["a", "b"]

    def __init__(self, m=40, sigma=0.1, seed=1):
        rng = np.random.default_rng(seed)
        t = np.linspace(0.0, 1.0, m)
        self.A = np.stack([np.ones(m), t], 1)
        self.y = self.A @ np.array([0.3, -1.2]) + sigma * rng.standard_normal(m)

    def residuals(self, th):
        return jnp.asarray(self.A) @ jnp.stack([th["a"], th["b"]]) - jnp.asarray(self.y)

    def closed_form(self):
        """Posterior under flat priors on (a, b) and on log σ: (a, b) is a
        Student t with ν = m − p about the least-squares θ̂ with scale
        s²(AᵀA)⁻¹ (covariance ν/(ν−2) times it); σ² is scaled-inverse-χ²(ν, s²),
        so log σ = ½ (log ν s² − log X), X ~ χ²_ν."""
        m, p = self.A.shape
        nu = m - p
        th, *_ = np.linalg.lstsq(self.A, self.y, rcond=None)
        s2 = float(np.sum((self.A @ th - self.y) ** 2)) / nu
        cov = nu / (nu - 2) * s2 * np.linalg.inv(self.A.T @ self.A)
        mean = np.append(th, 0.5 * (math.log(nu * s2) - digamma(nu / 2) - math.log(2)))
        std = np.append(np.sqrt(np.diag(cov)), 0.5 * math.sqrt(polygamma(1, nu / 2)))
        return th, mean, std


@pytest.mark.parametrize("vectorize,forward", [(True, False), (False, True)])
def test_nuts_matches_the_closed_form_linear_gaussian_posterior(vectorize, forward):
    """Mean and std of (a, b, log σ) from 4 chains of 1000 draws (vmapped, or
    in turn with the forward-mode gradient) agree with the closed form within
    4 Monte-Carlo standard errors (std/√ESS for the mean, std/√(2 ESS) for the
    std), R̂ < 1.05 and ESS > 400 for each (measured: within 2 standard errors
    for three seeds at 2000 draws; log σ mixes slowest, ESS about 1/4 of a
    or b's)."""
    prob = LinearFit()
    th, mean, std = prob.closed_form()
    params = [posterior.Param("a", -50.0, 50.0), posterior.Param("b", -50.0, 50.0)]
    post = posterior.sample(prob.residuals, params, {"a": th[0], "b": th[1]}, n_samples=1000, n_warmup=300,
                            n_chains=4, seed=0, vectorize_chains=vectorize, forward_gradient=forward,
                            log=lambda *a: None)
    got_mean, got_std, ess = post["u_mean"], post["u_std"], post["ess_bulk"]
    print("mean", got_mean, mean, "std", got_std, std, "ESS", ess, "R-hat", post["rhat"])
    assert np.all(post["rhat"] < 1.05)
    assert np.all(ess > 400)
    assert np.all(np.abs(got_mean - mean) < 4 * std / np.sqrt(ess))
    assert np.all(np.abs(got_std - std) < 4 * std / np.sqrt(2 * ess))
    assert post["divergences"] == 0
    assert posterior.diagnose(post) == (True, None)


def test_forward_mode_gradient_equals_reverse_mode():
    """The custom-VJP wrapper gives reverse mode's gradient (it only changes how it is computed)."""
    import jax

    def f(x):
        return jnp.stack([jnp.sin(x[0]) * x[1], x[0] ** 3, jnp.exp(x[1] - x[0])])

    g = posterior.forward_mode_gradient(f)
    x = jnp.array([0.3, -0.7])
    w = jnp.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(jax.grad(lambda x: w @ g(x))(x), jax.grad(lambda x: w @ f(x))(x), rtol=1e-12)


@pytest.mark.slow  # compiling NUTS around the model's gradient: about a minute on a free core
def test_nuts_on_the_real_model_writes_finite_outputs(tmp_path):
    """Plumbing end to end on the 1-D nonlocal model at 0.2 mm: a smooth twin
    at the truth, a short window, a few draws from the truth (forward-mode gradient: it
    compiles in about half the time of reverse mode), finite summaries, posterior.json
    and corner.png written."""
    t, y, _ = shots.twin_trace(spacing_mm=0.2, noise=0.01, seed=4, t_end=7.0)
    arrival = float(t[np.argmax(y >= 0.2 * y.max())])
    problem, _ = shots.make_fit(shots.Shot(t, y, {}), spacing_mm=0.2, window=(arrival - 0.5, arrival + 1.5))
    theta0 = {**shots.TRUTH, "t_shift": 0.3}
    post = posterior.sample_fit(problem, theta0, n_samples=4, n_warmup=4, n_chains=2, max_doublings=2,
                                forward_gradient=True, log=lambda *a: None)
    assert np.all(np.isfinite(post["values"])) and post["values"].shape == (2, 4, 4)
    s = posterior.write_outputs(post, str(tmp_path), truth={**theta0, "noise_sigma": 0.01})
    assert (tmp_path / "corner.png").stat().st_size > 0
    on_disk = json.loads((tmp_path / "posterior.json").read_text())
    assert on_disk["parameters"].keys() == s["parameters"].keys() == {"spall_strength", "d_crit", "t_shift",
                                                                      "noise_sigma"}
    assert 0.2 <= on_disk["parameters"]["spall_strength"]["mean"] <= 5.0
    assert on_disk["parameters"]["noise_sigma"]["mean"] == pytest.approx(0.01, rel=0.5)


def test_bad_nuts_options_are_refused_before_the_fit(tmp_path, capsys):
    """``--posterior nuts`` with one chain: one ``error:`` line, exit 2, nothing written."""
    from calibration import fit_spall

    rc = fit_spall.main(["--trace", "calibration/data/panov_synthetic.csv", "--out", str(tmp_path / "o"),
                         "--posterior", "nuts", "--nuts-chains", "1"])
    assert rc == 2 and "--nuts-chains" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
