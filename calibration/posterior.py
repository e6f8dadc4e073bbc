"""The posterior of a trace fit by NUTS (blackjax), beyond the Laplace approximation.

Parameters, each in its natural coordinate ``u`` with a flat prior on the
bounds: ``log Σ``, ``log D_crit`` (log-uniform within
:data:`calibration.fit_spall.BOUNDS`), ``t_shift`` (uniform within its
bounds) and the noise ``log σ`` (uniform within :data:`NOISE_BOUNDS`, the
Jeffreys prior).  The sampler moves in the unconstrained
``z = logit((u − lo)/(hi − lo))``; the log density in ``z`` is

    log p(z) = −m log σ − |r(θ)|² / (2σ²) + Σ_k log |du_k/dz_k|,
    log |du/dz| = log(hi − lo) + log s(z) + log s(−z)      (s the logistic)

with ``r`` [m] the residuals (GPa) of the fit window, independent Gaussian
noise of one σ.  :func:`sample` takes any residual function of a parameter
dict, so a test can hand it a linear problem with a closed-form posterior.

Recipe (:func:`sample`): the chains start at draws from the Laplace
approximation about the given point (the LM optimum), with the inverse mass
matrix its covariance in ``z``; blackjax's window adaptation (dense mass
matrix, step size for an acceptance of 0.8) runs for ``n_warmup`` steps,
then ``n_samples`` NUTS steps; the chains run one after another
(``vectorize_chains=False``, the default: on a CPU a ``vmap`` of the model
costs more than the same runs in turn) or side by side under ``vmap``.
Diagnostics: rank-normalised split-R̂ and bulk ESS
(``blackjax.diagnostics``, Vehtari et al. 2021).

The gradient of the log density is reverse mode through the checkpointed
time loop (the default), or with ``forward_gradient`` one ``jacfwd`` of the
residuals (:func:`forward_mode_gradient`), which compiles faster but runs
slower for three parameters (docs/calibration.md, *Posterior by NUTS*).
"""

from __future__ import annotations

import json
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.files import atomic_write, save_figure

from . import fit_spall
from .uncertainty import laplace

__all__ = ["Param", "fit_params", "NOISE_BOUNDS", "log_density", "forward_mode_gradient", "sample",
           "sample_fit", "write_outputs", "corner_plot", "check_options", "diagnose", "run_from_fit_json"]

#: bounds of the noise σ (GPa), log-uniform prior
NOISE_BOUNDS = (1e-4, 1.0)


class Param:
    """One sampled parameter: ``name``, bounds ``(lo, hi)`` of its physical
    value, ``log`` (prior flat in the log of the value, else in the value)
    and ``unit``."""

    def __init__(self, name, lo, hi, log=False, unit=""):
        if not lo < hi or (log and not lo > 0):
            raise ValueError(f"{name}: bounds ({lo}, {hi}) must increase (and be positive for a log parameter)")
        self.name, self.log, self.unit = name, bool(log), unit
        self.lo, self.hi = (math.log(lo), math.log(hi)) if log else (float(lo), float(hi))

    def u_of(self, value):
        """Natural coordinate (log of the value for a log parameter)."""
        return np.log(value) if self.log else np.asarray(value, float)

    def value_of(self, u):
        return jnp.exp(u) if self.log else u

    def __repr__(self):
        return f"Param({self.name!r}, log={self.log})"


def fit_params(names):
    """:class:`Param` list for fit parameters (BOUNDS, UNITS; Σ and D_crit in log)."""
    return [Param(n, *fit_spall.BOUNDS[n], log=n != "t_shift", unit=fit_spall.UNITS[n]) for n in names]


def _u_of_z(p, z):
    return p.lo + (p.hi - p.lo) * jax.nn.sigmoid(z)


def _z_of_u(p, u):
    s = np.clip((np.asarray(u, float) - p.lo) / (p.hi - p.lo), 1e-12, 1 - 1e-12)
    return np.log(s / (1 - s))


def _dz_du(p, z):
    s = 1.0 / (1.0 + np.exp(-np.asarray(z, float)))
    return 1.0 / ((p.hi - p.lo) * s * (1 - s))


def forward_mode_gradient(f):
    """``f`` (vector -> vector) whose reverse-mode derivative is computed by
    ``jax.jacfwd`` (one tangent per input) instead of transposing ``f``:
    ``jax.grad`` of a scalar of ``f(x)`` then costs one forward-mode
    Jacobian, cheaper than reverse mode for a few inputs through a long
    checkpointed loop."""

    @jax.custom_vjp
    def g(x):
        return f(x)

    def fwd(x):
        J, y = jax.jacfwd(lambda xx: (f(xx), f(xx)), has_aux=True)(x)
        return y, J

    def bwd(J, ct):
        return (ct @ J,)

    g.defvjp(fwd, bwd)
    return g


def log_density(residuals, params, noise=Param("noise_sigma", *NOISE_BOUNDS, log=True, unit="GPa"),
                forward_gradient=False):
    """``z [p + 1] -> log p(z)`` (module docstring): ``residuals(theta: dict) -> r [m]``
    with ``theta`` the physical values of ``params``; the last entry of ``z``
    is the noise's."""
    names = [p.name for p in params]

    def r_of_u(u):
        return residuals({n: p.value_of(u[k]) for k, (n, p) in enumerate(zip(names, params))})

    r_fn = forward_mode_gradient(r_of_u) if forward_gradient else r_of_u
    allp = list(params) + [noise]

    def logp(z):
        u = jnp.stack([_u_of_z(p, z[k]) for k, p in enumerate(allp)])
        r = r_fn(u[:-1])
        log_sigma = u[-1]
        m = r.shape[0]
        jac = sum(math.log(p.hi - p.lo) + jax.nn.log_sigmoid(z[k]) + jax.nn.log_sigmoid(-z[k])
                  for k, p in enumerate(allp))
        return -m * log_sigma - 0.5 * jnp.sum(r * r) * jnp.exp(-2.0 * log_sigma) + jac

    return logp, r_of_u


def _laplace_u(r_of_u, u0):
    """Laplace covariance in ``u`` at ``u0`` and the residual s² (GN Jacobian by forward mode)."""
    u0 = jnp.asarray(u0)
    r = np.asarray(r_of_u(u0))
    J = np.asarray(jax.jacfwd(r_of_u)(u0))
    lp = laplace(J, r)
    return lp["cov"], lp["s2"], len(r)


def sample(residuals, params, theta0, *, n_samples=200, n_warmup=100, n_chains=4, seed=0, max_doublings=6,
           noise=None, forward_gradient=False, vectorize_chains=False,
           log=print):
    """NUTS samples of the posterior (module docstring).

    Parameters
    ----------
    residuals : callable
        ``theta (dict name -> value) -> r [m]`` (GPa), pure and differentiable.
    params : list of :class:`Param`
    theta0 : dict
        Start (physical values; e.g. the least-squares optimum).
    n_samples, n_warmup, n_chains : int
        Draws kept per chain, window-adaptation steps, chains (vmapped).
    max_doublings : int
        NUTS tree depth limit (at most ``2**max_doublings − 1`` leapfrog steps a draw).
    forward_gradient, vectorize_chains : bool
        Gradient by ``jacfwd`` instead of reverse mode; chains under ``vmap``
        instead of in turn (module docstring).

    Returns
    -------
    dict
        ``names`` (the params and ``noise_sigma``), ``u`` [C, S, p+1] (natural
        coordinates), ``values`` [C, S, p+1] (physical), ``ess_bulk`` and
        ``rhat`` [p+1], ``mean``/``std`` of the values and of ``u``,
        ``divergences``, ``acceptance``, ``step_size`` [C], ``gradient_evaluations``,
        wall times (``compile_s`` of the whole program, ``run_s`` of warmup and draws)
        and the Laplace start (``laplace_cov_u``).
    """
    import blackjax

    noise = noise or Param("noise_sigma", *NOISE_BOUNDS, log=True, unit="GPa")
    logp, r_of_u = log_density(residuals, params, noise, forward_gradient)
    allp = list(params) + [noise]
    u0 = np.array([p.u_of(theta0[p.name]) for p in params], float)
    cov_u, s2, m = _laplace_u(r_of_u, u0)
    u0 = np.append(u0, 0.5 * math.log(s2))
    cov_u = np.pad(cov_u, ((0, 1), (0, 1)))
    cov_u[-1, -1] = 1.0 / (2.0 * max(m - len(params), 1))  # Var(log s) of a χ² with m − p dof
    z0 = np.array([_z_of_u(p, u0[k]) for k, p in enumerate(allp)])
    d = np.array([_dz_du(p, z0[k]) for k, p in enumerate(allp)])
    cov_z = d[:, None] * cov_u * d[None, :]
    if not np.all(np.isfinite(cov_z)):
        raise ValueError("the Laplace covariance at the start is not finite: no sensitivity to a parameter")
    key = jax.random.PRNGKey(seed)
    k_init, k_warm, k_samp = jax.random.split(key, 3)
    chol = np.linalg.cholesky(cov_z + 1e-12 * np.diag(np.diag(cov_z)))
    starts = jnp.asarray(z0)[None] + jax.random.normal(k_init, (n_chains, len(z0))) @ jnp.asarray(chol).T

    # blackjax mixes bool and int scalars (its tree building), which strict
    # dtype promotion (the test-suite's) refuses: standard promotion for the sampler
    with jax.numpy_dtype_promotion("standard"):
        zs, n_steps, div, acc, step_size, t_compile, t_run = _run_nuts(blackjax, logp, cov_z, starts, k_warm, k_samp,
                                                                 n_chains, n_warmup, n_samples, max_doublings,
                                                                 vectorize_chains, log)
    zs = np.asarray(zs)
    u = np.stack([np.asarray(_u_of_z(p, zs[..., k])) for k, p in enumerate(allp)], -1)
    values = np.stack([np.exp(u[..., k]) if p.log else u[..., k] for k, p in enumerate(allp)], -1)
    ess, rhat = _diagnostics(u)
    names = [p.name for p in allp]
    out = {
        "names": names, "units": [p.unit for p in allp], "log": [p.log for p in allp],
        "u": u, "values": values,
        "mean": values.reshape(-1, len(names)).mean(0), "std": values.reshape(-1, len(names)).std(0, ddof=1),
        "u_mean": u.reshape(-1, len(names)).mean(0), "u_std": u.reshape(-1, len(names)).std(0, ddof=1),
        "ess_bulk": ess, "rhat": rhat,
        "divergences": int(np.sum(np.asarray(div))), "acceptance": float(np.mean(np.asarray(acc))),
        "step_size": np.asarray(step_size), "gradient_evaluations": int(np.sum(np.asarray(n_steps))),
        "mean_tree_steps": float(np.mean(np.asarray(n_steps))),
        "compile_s": t_compile, "run_s": t_run, "n_samples": n_samples, "n_warmup": n_warmup,
        "n_chains": n_chains, "seed": seed, "max_doublings": max_doublings, "residuals": m,
        "start_u": u0, "laplace_cov_u": cov_u,
    }
    log(f"sampling: {out['gradient_evaluations']} gradients in the draws, {out['divergences']} divergences, "
        f"acceptance {out['acceptance']:.2f}")
    ok, why = diagnose(out)
    if not ok:
        log(f"WARNING: {why}")
    for k, n in enumerate(names):
        log(f"  {n:15s} mean {out['mean'][k]:.6g} std {out['std'][k]:.3g}  ESS {ess[k]:.0f}  R-hat {rhat[k]:.3f}")
    return out


def _run_nuts(blackjax, logp, cov_z, starts, k_warm, k_samp, n_chains, n_warmup, n_samples, max_doublings,
              vectorize_chains, log):
    """Window adaptation then NUTS draws, one compiled program per chain
    (compiled ahead, so its compile time is measured apart); chains under
    ``vmap`` (``vectorize_chains``) or one after another."""
    warmup = blackjax.window_adaptation(blackjax.nuts, logp, is_mass_matrix_diagonal=False,
                                        initial_inverse_mass_matrix=jnp.asarray(cov_z),
                                        max_num_doublings=max_doublings)

    def chain(kw, ks, z):
        (st, par), _ = warmup.run(kw, z, num_steps=n_warmup)
        kern = blackjax.nuts(logp, par["step_size"], par["inverse_mass_matrix"], max_num_doublings=max_doublings)

        def step(st, kk):
            st, info = kern.step(kk, st)
            return st, (st.position, info.num_integration_steps, info.is_divergent, info.acceptance_rate)

        return jax.lax.scan(step, st, jax.random.split(ks, n_samples))[1], par["step_size"]

    kw, ks = jax.random.split(k_warm, n_chains), jax.random.split(k_samp, n_chains)
    t0 = time.perf_counter()
    if vectorize_chains:
        run = jax.jit(jax.vmap(chain)).lower(kw, ks, starts).compile()
    else:
        run = jax.jit(chain).lower(kw[0], ks[0], starts[0]).compile()
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    if vectorize_chains:
        out = jax.block_until_ready(run(kw, ks, starts))
    else:
        outs = [jax.block_until_ready(run(kw[c], ks[c], starts[c])) for c in range(n_chains)]
        out = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *outs)
    t_run = time.perf_counter() - t0
    (zs, n_steps, div, acc), step_size = out
    log(f"NUTS: compiled in {t_compile:.1f} s, {n_chains} chains x ({n_warmup} warmup + {n_samples} draws) in "
        f"{t_run:.1f} s; step sizes " + ", ".join(f"{x:.3g}" for x in np.asarray(step_size)))
    return zs, n_steps, div, acc, step_size, t_compile, t_run

def _diagnostics(u):
    """Bulk ESS and rank-normalised split-R̂ per parameter of ``u`` [C, S, p]."""
    from blackjax.diagnostics import ess_bulk, rhat

    with jax.numpy_dtype_promotion("standard"):  # blackjax mixes Python floats and int64 arrays
        ess = np.array([float(ess_bulk(u[..., k])) for k in range(u.shape[-1])])
        rh = np.array([float(rhat(u[..., k])) if u.shape[0] >= 2 else float("nan") for k in range(u.shape[-1])])
    return ess, rh


def sample_fit(problem, theta0, **kw):
    """:func:`sample` for a :class:`calibration.fit_spall.Fit` (its free
    parameters, ``Fit.residuals``) from ``theta0`` (e.g. fit.json's values)."""
    params = fit_params(problem.names)
    fixed = dict(problem.fixed)
    return sample(lambda th: problem.residuals({**fixed, **th}), params, theta0, **kw)


def corner_plot(post, path, truth=None):
    """Corner plot of the physical values (histograms, pairwise scatter), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names, v = post["names"], post["values"].reshape(-1, len(post["names"]))
    p = len(names)
    fig, axes = plt.subplots(p, p, figsize=(2.2 * p, 2.2 * p), squeeze=False)
    for i in range(p):
        for j in range(p):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(v[:, i], bins=30, color="C0", alpha=0.8)
                ax.set_yticks([])
            else:
                ax.plot(v[:, j], v[:, i], ".", ms=2, alpha=0.4)
                if truth and names[i] in truth and names[j] in truth:
                    ax.plot(truth[names[j]], truth[names[i]], "r+", ms=10)
            if truth and i == j and names[i] in truth:
                ax.axvline(truth[names[i]], color="r", lw=1)
            if i == p - 1:
                ax.set_xlabel(f"{names[j]} ({post['units'][j]})", fontsize=8)
            if j == 0 and i > 0:
                ax.set_ylabel(f"{names[i]} ({post['units'][i]})", fontsize=8)
            ax.tick_params(labelsize=6)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def summary(post) -> dict:
    """The JSON-able part of :func:`sample`'s result."""
    def per(key):
        return {n: float(post[key][k]) for k, n in enumerate(post["names"])}

    out = {"parameters": {n: {"unit": post["units"][k], "prior": "log-uniform" if post["log"][k] else "uniform",
                              "mean": float(post["mean"][k]), "std": float(post["std"][k]),
                              "ess_bulk": float(post["ess_bulk"][k]), "rhat": float(post["rhat"][k])}
                          for k, n in enumerate(post["names"])},
           "min_ess_bulk": float(np.min(post["ess_bulk"])), "max_rhat": float(np.max(post["rhat"])),
           "natural_mean": per("u_mean"), "natural_std": per("u_std")}
    for k in ("divergences", "acceptance", "gradient_evaluations", "mean_tree_steps", "compile_s", "run_s",
              "n_samples", "n_warmup", "n_chains", "seed", "max_doublings", "residuals"):
        out[k] = post[k]
    out["step_size"] = np.asarray(post["step_size"]).tolist()
    out["converged"], out["warning"] = diagnose(post)
    out["laplace_std_natural"] = {n: float(math.sqrt(post["laplace_cov_u"][k, k]))
                                  for k, n in enumerate(post["names"])}
    return out


#: diagnostics a posterior must pass to be read (Vehtari et al. 2021: R̂ < 1.01
#: for a final result; 1.05 here for short runs)
RHAT_MAX, ESS_MIN = 1.05, 100.0


def diagnose(post):
    """``(ok, message)``: no divergent transition, every R̂ below
    :data:`RHAT_MAX` and every bulk ESS above :data:`ESS_MIN`."""
    bad = []
    if post["divergences"]:
        bad.append(f"{post['divergences']} divergent transitions")
    rh = np.asarray(post["rhat"], float)
    if not np.all(rh < RHAT_MAX):
        bad.append(f"R-hat up to {np.nanmax(np.where(np.isfinite(rh), rh, np.inf)):.3g} (>= {RHAT_MAX})")
    ess = np.asarray(post["ess_bulk"], float)
    if not np.all(ess > ESS_MIN):
        bad.append(f"bulk ESS down to {np.nanmin(ess):.3g} (<= {ESS_MIN:g})")
    if not bad:
        return True, None
    return False, "not a usable posterior: " + "; ".join(bad)


def write_outputs(post, out, extra=None, truth=None):
    """``posterior.json`` and ``corner.png`` in ``out`` (atomic writes); returns the JSON dict."""
    os.makedirs(out, exist_ok=True)
    s = {**summary(post), **(extra or {})}
    s = fit_spall._json_safe(s)
    with atomic_write(os.path.join(out, "posterior.json")) as f:
        f.write(json.dumps(s, indent=2, allow_nan=False))
    corner_plot(post, os.path.join(out, "corner.png"), truth=truth)
    return s


def check_options(n_samples, n_chains):
    """One-line ``ValueError`` on NUTS options the diagnostics cannot use (before the fit)."""
    if not n_samples >= 4:
        raise ValueError(f"--nuts-samples = {n_samples}: expected at least 4 draws per chain (split R-hat)")
    if not n_chains >= 2:
        raise ValueError(f"--nuts-chains = {n_chains}: expected at least 2 chains (R-hat compares chains)")


def run_from_fit_json(out, trace, *, dim=1, spacing_mm=0.05, damage_model="cochran-banner", width=None,
                      softening=None, column=None, t_split=3.5, n_samples=200, n_chains=4, n_warmup=None, seed=0,
                      log=print):
    """The ``--posterior nuts`` step of ``calibration.fit_spall``: rebuild the
    fit's problem (the same model config and window as ``out/fit.json``),
    sample from its fitted values, write ``posterior.json`` and ``corner.png``
    beside fit.json (``n_warmup`` default: ``n_samples`` adaptation steps)."""
    check_options(n_samples, n_chains)
    n_warmup = n_samples if n_warmup is None else n_warmup
    with open(os.path.join(out, "fit.json")) as f:
        fj = json.load(f)
    cfg = fit_spall._model_config(dim, spacing_mm, damage_model, width, softening)
    tr, _, _ = fit_spall.prepare_trace(trace, cfg, column=column, t_split=t_split)
    window = tuple(fj["window_us"])
    model = fit_spall.SpallModel(cfg, t_split=t_split, t_end=window[1] + fit_spall.BOUNDS["t_shift"][1] + 0.1)
    names = list(fj["fitted"])
    fixed = {k: v["value"] for k, v in fj.get("fixed", {}).items()}
    problem = fit_spall.Fit(model, tr.time_us, tr.stress_GPa, names, fixed=fixed, window=window)
    theta0 = {k: v["value"] for k, v in fj["fitted"].items()}
    t0 = time.perf_counter()
    post = sample_fit(problem, theta0, n_samples=n_samples, n_chains=n_chains, n_warmup=n_warmup, seed=seed, log=log)
    extra = {"trace": tr.source, "start": theta0, "model": fj.get("model"), "window_us": list(window),
             "wall_s": round(time.perf_counter() - t0, 2)}
    s = write_outputs(post, out, extra)
    log(f"wrote {out}/posterior.json, corner.png")
    return s

