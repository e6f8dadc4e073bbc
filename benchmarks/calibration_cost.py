"""Cost of the differentiable Panov model with the nonlocal law (calibration.shots).

Wall time of one forward trace, one forward-mode Jacobian of the residuals in
(Σ, D_crit, t_shift), one reverse-mode gradient of the loss, and a ``vmap`` of
``--batch`` forward traces; each compiled once (first call, "compile + run")
and then run again ("run")::

    python benchmarks/calibration_cost.py [--spacing 0.05] [--batch 8] [--only forward,jacfwd,grad,vmap]

The "measurement" is a twin of the smooth model at the truth (no noise); the
pre-run up to t_split is outside the timings (its time is printed).
"""

import argparse
import json
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from calibration import shots  # noqa: E402


def timed(f, *a):
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*a))
    t1 = time.perf_counter()
    jax.block_until_ready(f(*a))
    return out, t1 - t0, time.perf_counter() - t1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spacing", type=float, default=0.05)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--only", default="forward,jacfwd,grad,vmap")
    a = ap.parse_args()
    which = a.only.split(",")
    t0 = time.perf_counter()
    t, y, _ = shots.twin_trace(spacing_mm=a.spacing, noise=0.0)
    t_twin = time.perf_counter() - t0
    shot = shots.Shot(t, y, {})
    t0 = time.perf_counter()
    problem, model = shots.make_fit(shot, spacing_mm=a.spacing)
    t_pre = time.perf_counter() - t0
    n = model.sim.carry.state.D.shape[0]
    print(f"spacing {a.spacing} mm: particles {n}, dt {model.dt:.4g} us, scan {model.n_outer} x {model.n_inner} steps "
          f"(t_split {model.t_split} us); twin run {t_twin:.1f} s, pre-run {t_pre:.1f} s")
    z = problem.z0({**shots.TRUTH, "t_shift": 0.3})
    r = shots.residual_fn(problem)
    out = {"spacing_mm": a.spacing, "steps_differentiable": model.n_outer * model.n_inner,
           "residuals": int(r(z).shape[0])}
    th = {"spall_strength": jnp.asarray(1.2), "d_crit": jnp.asarray(0.007)}
    if "forward" in which:
        _, c, s = timed(jax.jit(model.trace), th)
        out["forward"] = (c, s)
    if "jacfwd" in which:
        J, c, s = timed(jax.jit(jax.jacfwd(r)), z)
        out["jacfwd"] = (c, s)
        print("J column norms", np.linalg.norm(np.asarray(J), axis=0))
    if "grad" in which:
        g, c, s = timed(jax.jit(jax.grad(lambda zz: jnp.mean(r(zz) ** 2))), z)
        out["grad"] = (c, s)
    if "vmap" in which:
        zs = z + 0.05 * jnp.asarray(np.random.default_rng(0).standard_normal((a.batch, 3)))
        f = jax.jit(jax.vmap(lambda zz: model.trace({k: v for k, v in problem.theta(zz).items() if k != "t_shift"})))
        _, c, s = timed(f, zs)
        out[f"vmap{a.batch}"] = (c, s)
    for k, v in out.items():
        if isinstance(v, tuple):
            print(f"{k:10s} compile+run {v[0]:7.2f} s   run {v[1]:7.2f} s   (compile ≈ {v[0] - v[1]:.2f} s)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
