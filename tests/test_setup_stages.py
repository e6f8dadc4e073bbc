"""The set-up's compiled stages (``precision.setup_jit``: one program per
stage instead of one per operation) give the bytes of their op-by-op
evaluation: kernel gradients, values and normalised areas for every kernel
and dimension, the reference correction, the EOS's initial state and the
reference moduli of every library material."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxsph import api, builder, precision  # noqa: E402
from jaxsph.damage.area import normalised_area  # noqa: E402
from jaxsph.materials import LIBRARY, make_material  # noqa: E402
from jaxsph.materials.point import MaterialPoint  # noqa: E402
from jaxsph.solvers import tlsph  # noqa: E402
from jaxsph.sph import bonds  # noqa: E402
from jaxsph.sph.kernels import KERNELS, make_kernel  # noqa: E402


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("dim", (1, 2, 3))
@pytest.mark.parametrize("name", KERNELS)
def test_kernel_values_are_the_op_by_op_bytes(name, dim):
    kern = make_kernel(name, dim)
    rng = np.random.default_rng(dim)
    n, K = 200, 12
    sp = rng.uniform(0.004, 0.006, n + K)
    nbr = rng.integers(0, n + K, (n, K))
    hij = 0.5 * 1.3 * (sp[:n, None] + sp[nbr])
    dX = rng.uniform(-1.0, 1.0, (n, K, dim)) * (kern.kappa * hij / np.sqrt(dim))[..., None]
    dX[0, 0] = 0.0  # a zero separation (self slot)
    rij = np.linalg.norm(dX, axis=-1)
    put = jax.device_put
    args = [put(a) for a in (dX, hij, rij, sp[:n, None], sp[nbr])]
    g, w, area = bonds.kernel_values(kern, name, dim, *args)
    assert _same(g, kern.grad(args[0], args[1]))
    assert _same(w, kern.w(jnp.linalg.norm(args[0], axis=-1), args[1]))
    assert _same(area, normalised_area(args[2], args[1], args[3], args[4], dim, name))


@pytest.mark.parametrize("dim, sets", [(1, {}), (2, {"extrusion__n_transverse": 3}),
                                       (3, {"extrusion__n_transverse": 2, "sph__spacing": "0.2 mm"})])
def test_reference_correction_is_the_op_by_op_bytes(dim, sets):
    sim = api.build(api.config_for("panov", dim=dim, damage__model="none", **sets))
    g = sim.geom
    wb = g.mask.astype(g.grad0.dtype)
    L = tlsph.correction_matrix(g, wb)
    assert _same(g.L0, L)
    assert _same(g.gt0, tlsph.corrected_gradient(g, L))
    assert _same(g.L0, builder._corrected_rows(True, tlsph.moment_matrix(g, wb), g.grad0)[0])


def _materials():
    out = []
    for lib_name, entry in LIBRARY.items():
        for strength in entry.sets["strength"]:
            for eos in entry.sets["eos"]:
                try:
                    out.append(make_material(lib_name, dict(entry, eos=eos, strength=strength)))
                except ValueError:  # e.g. a temperature-dependent strength without cp
                    pass
    return out


def test_initial_state_and_moduli_are_the_op_by_op_bytes():
    mats = _materials()
    assert len(mats) > len(LIBRARY)
    for mat in mats:
        one = jax.device_put(np.ones((), mat.rho0.dtype))
        z = jax.device_put(np.zeros((), mat.rho0.dtype))
        e, p = builder._initial_energy_pressure(mat.eos, one)
        e_ref = one * mat.eos.initial_energy()
        assert _same(e, e_ref) and _same(p, mat.eos.pressure(one, e_ref)), mat.name
        hist = {k: mat.initial_history(k, 1, z.dtype)[0] for k in mat.history_names}
        pt0 = MaterialPoint(eps_p=z, rate=z, J=one, E=z, p=z, history=hist)
        K, G = builder._moduli_at(mat.eos, mat.strength, pt0)
        assert _same(K, mat.eos.reference_bulk_modulus()), mat.name
        assert _same(G, mat.strength.shear_modulus(pt0)), mat.name


def test_only_stages_with_transcendentals_run_op_by_op():
    """The polynomial kernels' stage is one program; the Gaussian's (``exp``) runs op by op."""
    a = [np.ones((5, 4, 2)), np.ones((5, 4)), np.ones((5, 4)), np.ones((5, 1)), np.ones((5, 4))]
    for name, expected in (("cubic", False), ("wendland", False), ("gaussian", True)):
        jaxpr = jax.make_jaxpr(bonds.kernel_values.__wrapped__, static_argnums=(0, 1, 2))(
            make_kernel(name, 2), name, 2, *a)
        assert precision._approximates(jaxpr.jaxpr) == expected, name
