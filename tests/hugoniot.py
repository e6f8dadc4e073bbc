"""Independent reference solutions (numpy/scipy only, no jaxsph code).

Rankine–Hugoniot states from the Mie–Grüneisen parameters (DYNA3D EOS 4
form, written out again here), with elastic-perfectly... linear-hardening
strength in uniaxial strain, and impedance matching.  Units: g/cc, km/s, GPa.
"""

import numpy as np
from scipy.optimize import brentq


def gruneisen_AB(J, rho0, C, S1, S2, S3, g0, a):
    """p = A + B E (E per reference volume, GPa)."""
    mu = 1.0 / J - 1.0
    rc2 = rho0 * C**2
    if mu > 0:
        num = rc2 * mu * (1 + (1 - g0 / 2) * mu - a / 2 * mu**2)
        den = 1 - (S1 - 1) * mu - S2 * mu**2 / (mu + 1) - S3 * mu**3 / (mu + 1) ** 2
        A = num / den**2
    else:
        A = rc2 * mu
    return A, g0 + a * mu


def hugoniot_state(up, mat, strength=False):
    """Single shock from rest to particle velocity ``up`` (km/s).

    Hydrodynamic: σ = p.  With strength (uniaxial strain, yielded): σ = p + 2/3 Y
    with Y = σ0 + Ep ε_p, ε_p = (2/3|ln J| - σ0/(3G)) / (1 + Ep/(3G)).
    The jump conditions σ = ρ0 Us up, 1 - J = up/Us, E = ½ σ (1 - J) give σ(J)
    from momentum/mass and from the EOS; solve for J.  Returns (σ, Us, J).
    """
    rho0 = mat["rho0"]

    def sigma_eos(J):
        dev = 0.0
        if strength:
            G, s0, Ep = mat["G"], mat["sigma0"] * 1e-3, mat["Ep"] * 1e-3
            ep = max((2 / 3 * abs(np.log(J)) - s0 / (3 * G)) / (1 + Ep / (3 * G)), 0.0)
            dev = 2 / 3 * (s0 + Ep * ep)
        A, B = gruneisen_AB(J, rho0, mat["C"] * 1e-3, mat["S1"], mat["S2"], mat["S3"], mat["gamma0"], mat["a"])
        # σ = A + B E + dev with E = ½ σ (1 - J)  ->  σ (1 - ½ B (1-J)) = A + dev
        return (A + dev) / (1 - 0.5 * B * (1 - J))

    def f(J):
        return rho0 * up**2 / (1 - J) - sigma_eos(J)

    J = brentq(f, 0.5, 1 - 1e-9)
    s = rho0 * up**2 / (1 - J)
    return s, up / (1 - J), J


def symmetric_impact(v, mat, strength=False):
    """Like-on-like impact at ``v`` (km/s): up = v/2."""
    return hugoniot_state(v / 2, mat, strength)


def hel(mat):
    """Hugoniot elastic limit σ_HEL = Y0 (1-ν)/(1-2ν) (GPa), ν from K = ρ0 C², G."""
    K = mat["rho0"] * (mat["C"] * 1e-3) ** 2
    G = mat["G"]
    nu = (3 * K - 2 * G) / (2 * (3 * K + G))
    return mat["sigma0"] * 1e-3 * (1 - nu) / (1 - 2 * nu)


def transmitted_stress(v, flyer, window, strength=True):
    """Impedance matching at the target/window interface after a symmetric
    flyer/target impact at ``v``: the target's release path approximated by
    its Hugoniot reflected about the shocked state (a standard approximation,
    e.g. Meyers, Dynamic Behavior of Materials §4), intersected with the
    window's Hugoniot.  Returns (σ, u) in GPa, km/s."""
    u1 = v / 2
    s1, _, _ = symmetric_impact(v, flyer, strength)

    def release(u):  # reflected Hugoniot through (u1, s1): σ(u) = σ_H(2 u1 - u)
        return hugoniot_state(2 * u1 - u, flyer, strength)[0] if 2 * u1 - u > 1e-6 else 0.0

    def g(u):
        return release(u) - hugoniot_state(u, window, strength)[0]

    u = brentq(g, 1e-4, 2 * u1 - 1e-4)
    return hugoniot_state(u, window, strength)[0], u
