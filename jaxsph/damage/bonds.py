"""Inter-particle bond damage (SPEC §5, thesis §7–8).

State per bond copy: ``D [N, K]`` damage in [0, 1], ``flag [N, K]``
initiation flag (history, never reset), ``S [N, K]`` accumulated void-opening
length (accumulated forms).  Both copies of a bond always carry the same
values (``max`` over the pair at the end of every update).  ``(1 - D)``
scales the bond's force; a bond with ``D >= 1`` leaves every sum.

The update runs *before* the constitutive update, from the previous step's
fields (thesis Table 7.4-1): the bond traction from ``σⁿ`` without artificial
viscosity, the volume change from ``d^{n-1/2}``.

Initiation (``static.initiation``):

- ``"normal"`` (default): ``T_i = n·σ_i·n``, the direct stress along the bond;
- ``"thesis"``: the thesis' shortcut ``T_i = |σ_i n| sign((σ_i n)·n)``
  (includes shear).

``T_ij = (T_i + T_j)/2``; flagged when ``T_ij > Σ``.  Growth gate
(``static.damage_gate``): ``"flag"`` (default, the thesis) lets a flagged bond
grow whenever its law says, the flag being history; ``"traction"`` lets it
grow only while ``T_ij > Σ`` at that step, so the release from a nearby crack
arrests it (needed for fragmentation under a uniform, sustained stretch such
as the expanding ring, where a history flag fails every bond together).

Growth laws (``static.damage``), for flagged bonds:

- ``"linear"``: ``D += 1/N_f`` per step;
- ``"cochran-banner-thesis"``: ``dV = Δt/2 (V_i tr d_i + V_j tr d_j)``,
  ``D_CB = dV/|A_ij|``, ``ΔD = (max(D_CB, 0)/D_crit)^{2/3}`` per step;
- ``"cochran-banner-total"``: ``D ← (D + max(D_CB, 0)/D_crit)^{2/3}``
  (thesis §8.4.1.3), never decreasing;
- ``"mod-a"``: as the thesis form with ``dV = ½(V_i+V_j) max(0, Δl/l)``;
- ``"mod-b"``: ``ΔD = (max(0, Δl)/D_crit)^{2/3}`` (no area);
- ``"cochran-banner-volume"``: the accumulated form as Cochran and Banner
  wrote it, ``S += max(D_CB, 0)``, ``D = min((S/D_crit)^{2/3}, 1)``
  (time-step invariant, but with ``D_crit = 0.007 cm`` a bond never fails in
  the Panov case: the elastic opening before softening is ~1 µm, measured
  max D = 0.9 at 10 µs);
- ``"cochran-banner"`` (**default**): the rate form, dimension-consistent and
  convergent (issue #3 items 8–9)::

      ẇ_ij = max(dV_ij/dt, 0) / A_ij            (void-opening rate, cm/µs)
      dD_ij/dt = (ẇ_ij / c̄_ij)^{2/3} · c̄_ij / D_crit

  with ``dV_ij/dt = ½(V_i + V_j) l̇_ij / l_ij`` (the bond's own opening,
  ``damage.volume = "bond"``) or ``½(V_i tr d_i + V_j tr d_j)`` (the
  thesis' dV, ``"particles"``), ``A_ij`` the normalised area and ``c̄`` the
  bond's mean longitudinal sound speed.

  *Why this form.* The thesis' increment ``ΔD = (ẇ Δt / D_crit)^{2/3}`` per
  step is a rate ``(ẇ/D_crit)^{2/3} Δt^{-1/3}``: it grows without bound as Δt
  shrinks (halving Δt gives 2^{1/3} = 1.26× the damage rate, and a finer
  lattice has a smaller Δt).  Replacing the step Δt by the one time scale the
  material offers for an opening of size ``D_crit``, ``τ = D_crit / c̄``,
  gives the rate above: it *is* the thesis' per-step increment for a step of
  length τ (0.018 µs for copper at 0.007 cm, about 7 of our 1× steps), keeps
  ``D_crit`` a void-opening length, and contains no Δt.  The accumulated
  form (``cochran-banner-volume``) is also Δt-free but has no softening
  runaway (see above).  Dimension consistency comes from the area: ``A_ij``
  is the 1-D interaction area of a bond of the same length times the
  particles' cross-section (:func:`normalised_area`), so the same bond in the
  same uniaxial-strain field has the same ``ẇ`` in 1-D, 2-D and 3-D, while the
  thesis' ``V_i V_j |∇W|`` carries the kernel's dimension-dependent
  normalisation.  The bond's own opening rate (rather than the particles'
  ``tr d``) sees the crack open even after ``(1 - D)`` has removed the bond
  from its particles' ``F``, which is what localises failure.

The area ``|A_ij|`` is the Swegle interaction area ``V0_i V0_j |∇₀W_ij|``
(``area = "interaction"``, the thesis' choice), a constant
(``area = "constant"``), or the dimension-consistent area
(``area = "normalised"``, see :func:`normalised_area`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..sph import linalg
from ..sph.ghosts import extend_scalar, extend_tensor, extend_vector

__all__ = ["LAWS", "INITIATIONS", "AREAS", "broken", "update", "particle_damage", "normalised_area",
           "bond_traction"]

LAWS = ("none", "linear", "cochran-banner", "cochran-banner-volume", "cochran-banner-thesis", "cochran-banner-total",
        "mod-a", "mod-b")
INITIATIONS = ("normal", "thesis")
AREAS = ("normalised", "interaction", "constant")
BREAKS = ("none", "maximum", "bond-break-1", "bond-break-2", "bond-break-3", "angular")


def broken(D, mask):
    """``[N, K]`` bool: bonds that no longer hold (``D >= 1``)."""
    return mask & (D >= 1.0)


def particle_damage(D, mask):
    """Per-particle damage: fraction of a particle's bonds that are broken ``[N]``."""
    nb = jnp.maximum(jnp.sum(mask, axis=1), 1)
    return jnp.sum(broken(D, mask), axis=1) / nb


def normalised_area(r, h, spacing_i, spacing_j, dim, kernel):
    """Dimension-consistent normalising area of a bond (cm²).

    The thesis' ``|A_ij| = V0_i V0_j |∇₀W_ij|`` carries the kernel's
    dimension-dependent normalisation: per unit of a particle's cross-section
    ``ℓ^{d-1}`` it is ``b_d (ℓ/h)^{d+1} |f'(q)|``, so the same bond in the same
    uniaxial-strain field gets a 3.5× smaller area (a larger ``D_CB``) in 3-D
    than in 1-D at ``h = 1.3 ℓ`` — the dimension dependence the thesis found.
    This area is the 1-D interaction area of a bond of the same length,
    ``ℓ_i ℓ_j |W'_1D(r, h)|``, times the cross-section ``(ℓ_i ℓ_j)^{(d-1)/2}``:
    identical to the thesis' in 1-D, and in 2-D/3-D it gives a bond the
    ``D_CB`` that the same bond has in 1-D.
    """
    from ..sph.kernels import make_kernel

    k1 = make_kernel(kernel, 1)
    a1 = spacing_i * spacing_j * jnp.abs(k1.dw_dr(r, h))
    return a1 * (spacing_i * spacing_j) ** (0.5 * (dim - 1))


POW_SCALE = 1e-3  # the smooth 2/3 power's offset is POW_SCALE * width


def _pow23(x, width):
    """``x^{2/3}`` for ``x >= 0`` (0 and a zero gradient at ``x = 0``); with a
    ``width`` (differentiable mode) ``(x + a)^{2/3} - a^{2/3}``,
    ``a = POW_SCALE · width``, whose slope at 0 is finite; → the hard form as
    ``width → 0``."""
    if width is None:
        safe = jnp.where(x > 0, x, 1.0)
        return jnp.where(x > 0, safe ** (2.0 / 3.0), 0.0)
    a = POW_SCALE * width
    return (jnp.maximum(x, 0.0) + a) ** (2.0 / 3.0) - a ** (2.0 / 3.0)


def bond_traction(sigma, sigma_e, nvec, nbr, mode: str, ends: bool = False):
    """``T_ij = (T_i + T_j)/2`` ``[N, K]`` from Cauchy stresses without ``q``
    (with ``ends``: the pair ``(T_i, T_j)``)."""
    sn_i = jnp.einsum("nab,nkb->nka", sigma, nvec)
    sn_j = jnp.einsum("nkab,nkb->nka", sigma_e[nbr], -nvec)
    if mode == "normal":
        Ti = jnp.sum(sn_i * nvec, -1)
        Tj = jnp.sum(sn_j * -nvec, -1)
    else:  # the thesis' shortcut |σ n| sign((σ n)·n); sign(0) = 0
        def t(sn, nn):
            mag = jnp.sqrt(jnp.maximum(jnp.sum(sn * sn, -1), 1e-300))
            return mag * jnp.sign(jnp.sum(sn * nn, -1))
        Ti, Tj = t(sn_i, nvec), t(sn_j, -nvec)
    if ends:
        return Ti, Tj
    return 0.5 * (Ti + Tj)


def update(state, geom, params, static, x_ext, x, J=None):
    """Return ``(D, flag, S, l_touch)`` for the next step (unchanged when
    damage is off).  ``J`` = det F of the state, if the caller has it already.

    ``l_touch`` (``contact.rest_length = at-damage``): a bond's length at the
    step it first took damage, the contact rest length of its pair, so a pair
    that plastic flow had already brought closer than a spacing is not pushed
    apart as its bond weakens (measured in the expanding ring: energy +78 %
    with the spacing as rest length, +2.8 % without contact)."""
    st = state
    if static.damage == "none":
        return st.D, st.flag, st.S, st.l_touch
    dp = params.damage
    dt = params.dt
    mask = geom.mask
    fm = mask.astype(st.D.dtype)
    xij = x_ext[geom.nbr] - x[:, None, :]
    l2 = jnp.sum(xij**2, -1)
    l = jnp.sqrt(jnp.where(l2 > 0, l2, 1.0))
    nvec = xij / l[..., None]

    sigma = st.cauchy(with_q=False)
    Ti, Tj = bond_traction(sigma, extend_tensor(sigma, geom), nvec, geom.nbr, static.initiation, ends=True)
    T = 0.5 * (Ti + Tj)
    sig = dp.spall_strength * geom.strength_scale

    def above(Tb):
        if static.smooth:  # relative width: the flag rises over ±width·Σ around T = Σ
            return jax.nn.sigmoid((Tb - sig) / (dp.width * sig))
        return (Tb > sig).astype(st.D.dtype)

    newflag = above(T)
    flag = jnp.maximum(st.flag, newflag * fm * geom.damage_region)
    # growth gate: the flag (history), or the present traction at *both* ends
    # (static.damage_gate = "traction"): a bond from a released particle into
    # a damaged zone, whose particles keep their (hardened) effective stress,
    # does not grow — with the mean the damaged zone ate its released
    # neighbours as a front (measured in the expanding ring)
    g = flag if static.damage_gate == "flag" else above(jnp.minimum(Ti, Tj)) * fm * geom.damage_region

    J = linalg.det(st.F) if J is None else J
    V = geom.V0[: static.n] * J
    Ve = extend_scalar(V, geom)
    trd = jnp.trace(st.d, axis1=-2, axis2=-1)
    trde = extend_scalar(trd, geom)
    if static.area == "interaction":
        A = geom.area0
    elif static.area == "constant":
        A = jnp.broadcast_to(dp.area, st.D.shape)
    else:
        A = geom.area_norm
    A = jnp.where(mask, A, 1.0)
    width = dp.width if static.smooth else None

    if static.damage in ("mod-a", "mod-b", "cochran-banner"):
        # l^n - l^{n-1}: x^{n-1} = x^n - Δt v^{n-1/2}
        vij = extend_vector(st.v, geom)[geom.nbr] - st.v[:, None, :]
        xprev = xij - dt * vij
        lprev = jnp.sqrt(jnp.maximum(jnp.sum(xprev**2, -1), 1e-300))
        dl = jnp.maximum(l - lprev, 0.0)
    if static.damage in ("cochran-banner-volume", "cochran-banner-thesis", "cochran-banner-total"):
        dV = 0.5 * dt * (V[:, None] * trd[:, None] + Ve[geom.nbr] * trde[geom.nbr])
        dcb = jnp.maximum(dV / A, 0.0)
    S = st.S
    D = st.D
    if static.damage == "linear":
        D = D + g * (1.0 / dp.steps_to_failure)
    elif static.damage == "cochran-banner-thesis":
        D = D + g * _pow23(dcb / dp.d_crit, width)
    elif static.damage == "cochran-banner-total":
        D = jnp.where(g > 0, jnp.maximum(D, _pow23(D + dcb / dp.d_crit, width)), D)
    elif static.damage == "mod-a":
        dV = 0.5 * (V[:, None] + Ve[geom.nbr]) * dl / lprev
        D = D + g * _pow23(jnp.maximum(dV / A, 0.0) / dp.d_crit, width)
    elif static.damage == "mod-b":
        D = D + g * _pow23(dl / dp.d_crit, width)
    elif static.damage == "cochran-banner":
        # rate form: dD/dt = (w'/c)^{2/3} c / D_crit with w' = dV/dt / A the
        # void-opening rate; = the thesis' per-step increment taken over the
        # fixed time τ = D_crit / c instead of Δt (see module docstring)
        if static.damage_volume == "bond":
            dVr = 0.5 * (V[:, None] + Ve[geom.nbr]) * dl / (lprev * dt)
        else:
            dVr = 0.5 * (V[:, None] * trd[:, None] + Ve[geom.nbr] * trde[geom.nbr])
        c = 0.5 * (geom.c_c[: static.n, None] + geom.c_c[geom.nbr])
        wdot = jnp.maximum(dVr / A, 0.0)
        S = S + g * wdot * dt
        D = D + g * dt * _pow23(wdot / c, width) * c / dp.d_crit
    elif static.damage == "cochran-banner-volume":
        S = S + g * dcb
        D = jnp.maximum(D, _pow23(S / dp.d_crit, width))
    else:  # pragma: no cover - validated at the boundary
        raise ValueError(f"unknown damage law {static.damage!r}")
    D = jnp.clip(D, 0.0, 1.0) * fm

    D = _break_criteria(D, geom, static, nvec, params)
    # both copies of a bond end the step equal (max over the pair)
    pair = lambda a: jnp.maximum(a, a[geom.partner_row, geom.partner_slot]) * fm  # noqa: E731
    D = pair(D)
    l_touch = st.l_touch
    if static.contact_rest == "at-damage":
        l_touch = jnp.where((D > 0) & ~jnp.isfinite(l_touch) & mask, l, l_touch)
    return D, pair(flag), pair(S), l_touch


def _break_criteria(D, geom, static, nvec, params):
    """Per-particle bond-break criteria (applied before the pair max)."""
    crit = static.break_criterion
    if crit == "none":
        return D
    if crit == "maximum":
        # every bond on one side (sign of n·x̂) takes that side's maximum damage
        side = jnp.sum(nvec * jnp.eye(nvec.shape[-1], dtype=D.dtype)[0], -1) > 0
        mx_pos = jnp.max(jnp.where(side & geom.mask, D, 0.0), axis=1, keepdims=True)
        mx_neg = jnp.max(jnp.where(~side & geom.mask, D, 0.0), axis=1, keepdims=True)
        return jnp.where(geom.mask, jnp.where(side, mx_pos, mx_neg), 0.0)
    if crit in ("bond-break-1", "bond-break-2", "bond-break-3"):
        # thesis §8.4.1.2 (1-D): per side, the 1st and 2nd neighbours by
        # reference distance; BB1: 1st broken -> 2nd broken; BB2: 2nd -> 1st;
        # BB3: either -> both
        dx = geom.dX[..., 0]
        r = jnp.where(geom.mask, jnp.abs(dx), jnp.inf)
        out = D
        for side in (dx > 0, dx < 0):
            rs = jnp.where(side, r, jnp.inf)
            k1 = jnp.argmin(rs, axis=1)
            rs2 = rs.at[jnp.arange(rs.shape[0]), k1].set(jnp.inf)
            k2 = jnp.argmin(rs2, axis=1)
            ok2 = jnp.isfinite(jnp.min(rs2, axis=1))
            rows = jnp.arange(rs.shape[0])
            b1 = (D[rows, k1] >= 1.0) & ok2
            b2 = (D[rows, k2] >= 1.0) & ok2
            hit2 = b1 if crit != "bond-break-2" else jnp.zeros_like(b1)
            hit1 = b2 if crit != "bond-break-1" else jnp.zeros_like(b2)
            out = out.at[rows, k2].set(jnp.where(hit2, 1.0, out[rows, k2]))
            out = out.at[rows, k1].set(jnp.where(hit1, 1.0, out[rows, k1]))
        return jnp.where(geom.mask, out, 0.0)
    if crit == "angular":
        # a broken bond breaks every bond of the particle within the cone θ_D/2 of it
        b = (D >= 1.0) & geom.mask
        cosang = jnp.einsum("nka,nja->nkj", nvec, nvec)
        near = cosang >= jnp.cos(0.5 * params.damage.theta)
        hit = jnp.any(near & b[:, None, :], axis=-1)
        return jnp.where(hit & geom.mask, 1.0, D)
    raise ValueError(f"unknown bond-break criterion {crit!r}")
