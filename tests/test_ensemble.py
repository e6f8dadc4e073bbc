"""Ensembles (``jaxsph.ensemble``, issue #14 item 7): one vmapped scan over
B parameter sets equals B separate runs.

Panov 1-D at 0.2 mm with damage (the target spalls by 7 µs), two members
differing in Σ, D_crit and the impact velocity.  Tolerance: gauges within
1e-9 of their peak (measured ~3e-13: vmap changes XLA's fusions, and the
hard damage model amplifies the last bit; a 1e-12 perturbation of the impact
speed moves pmma_3 by 2.6e-5 of its peak), the same bonds broken.
"""

import numpy as np
import pytest

from jaxsph import api
from jaxsph.ensemble import ensemble
from jaxsph.time import driver

VALUES = {"damage.spall_strength": [1.0, 1.4], "flyer.velocity": [304.0, 330.0], "damage.d_crit": [0.007, 0.005]}
UNITS = {"damage.spall_strength": "GPa", "flyer.velocity": "m/s", "damage.d_crit": "cm"}


@pytest.fixture(scope="module")
def cfg():
    return api.config_for("panov", dim=1, sph__spacing="0.2 mm", run__t_end="7 us")


@pytest.fixture(scope="module")
def ens(cfg):
    return ensemble(api.build(cfg), 7.0, 0.05, VALUES)


@pytest.mark.parametrize("j", [0, 1])
def test_member_equals_its_own_run(cfg, ens, j):
    c = cfg
    for k, v in VALUES.items():
        c = api.set_config(c, k, f"{v[j]!r} {UNITS[k]}")
    r = driver.run(api.build(c), 7.0, 0.05)
    np.testing.assert_allclose(ens.time, r.time, rtol=0, atol=1e-12)
    for g in r.gauges:
        err = np.max(np.abs(r.gauges[g] - ens.gauges[g][j])) / np.max(np.abs(r.gauges[g]))
        assert err < 1e-9, (g, err)
    D, De = np.asarray(r.sim.state.D), np.asarray(ens.carry.state.D[j])
    assert np.sum(D >= 1) > 0 and np.array_equal(D >= 1, De >= 1)
    assert not ens.failed[j]


def test_members_differ(ens):
    a, b = ens.gauge_GPa("pmma_3")
    assert np.max(np.abs(a - b)) > 0.1 * np.max(np.abs(a))


def test_bad_inputs(cfg):
    sim = api.build(cfg)
    with pytest.raises(KeyError, match="unknown ensemble parameter"):
        ensemble(sim, 1.0, 0.05, {"damage.nope": [1.0]})
    with pytest.raises(KeyError, match="no body"):
        ensemble(sim, 1.0, 0.05, {"nobody.velocity": [1.0]})
    with pytest.raises(ValueError, match="unequal"):
        ensemble(sim, 1.0, 0.05, {"damage.spall_strength": [1.0, 2.0], "damage.d_crit": [0.007]})
