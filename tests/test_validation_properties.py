"""Property-based test (hypothesis) of the input boundary: random ``--set``
values on random keys of every problem go through the same validation as
``jaxsph run ... --dry-run`` (the config, its time and physics checks, the
size estimate and the memory refusal).  Every outcome is an accepted config
or one :class:`~jaxsph.config.ConfigError` of one line: never another
exception (a traceback for the user), and never a silent acceptance of a
non-finite value.  Nothing is built, so no example allocates particles."""

import math

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from jaxsph import api
from jaxsph.cli import _config
from jaxsph.config import ConfigError
from jaxsph.estimate import check_fits
from jaxsph.problems import PROBLEMS

# (problem, dim) pairs, sectors included
CASES = [("panov", 1), ("panov", 2), ("panov", 3), ("ring", 2), ("taylor", 3), ("detonation-1d", 1),
         ("tnt-cube", 3), ("mock-holt", 2), ("mock-holt", 3)]

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, 1e9, 1e-9, 0.5, 2.0, 10.0, 100.0]),
    st.integers(min_value=-10**12, max_value=10**12),
)
WORDS = st.sampled_from(["", "abc", "none", "300 m/s", "1 km", "-5 mm", "nan mm", "1e400", "0x10", "true",
                         "1 GPa", "2 us", "'quoted'", "[1, 2]", "{a = 1}", "\u00e9", "1e-30 m", "7 parsecs",
                         "quarter", "full", "float32", "float16", "cochran-banner", "linear", "mean"])


def _literal(v):
    """A ``--set`` literal: numbers as TOML numbers, words as bare strings."""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    return str(v)


@st.composite
def sets(draw):
    problem, dim = draw(st.sampled_from(CASES))
    keys = sorted(PROBLEMS[problem].SCHEMA)
    n = draw(st.integers(min_value=1, max_value=3))
    items = []
    for _ in range(n):
        key = draw(st.sampled_from(keys))
        value = draw(st.one_of(NUMBERS, WORDS))
        items.append(f"{key}={_literal(value)}")
    return problem, dim, items


@settings(max_examples=int(__import__("os").environ.get("JAXSPH_HYPOTHESIS_EXAMPLES", 250)), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sets())
def test_every_set_is_a_config_or_one_clear_error(case):
    problem, dim, items = case
    dim = None if problem in ("ring", "taylor", "detonation-1d", "tnt-cube") else dim
    try:
        cfg = _config(problem, dim, items)
        est = api.estimate(cfg)
        check_fits(est)
    except ConfigError as e:
        msg = str(e)
        assert msg and "\n" not in msg, repr(msg)
        return
    # accepted: every resolved number is finite (a non-finite value is never let through)
    for k, v in api.resolve_config(cfg).items():
        if isinstance(v, float):
            assert math.isfinite(v), (k, v)
    assert est.n_particles >= 0 and est.peak_bytes > 0
    if est.dt_us is not None:
        assert math.isfinite(est.dt_us) and est.dt_us > 0


@pytest.mark.parametrize("problem,dim", CASES)
def test_defaults_pass_validation(problem, dim):
    """The property above is not vacuous: each problem's default config is
    accepted (3-D Mock–Holt at the coarse 9.5 mm of its 3-D runs: its 2 mm
    default is a 2-D spacing, refused in 3-D for memory)."""
    items = ["sph.spacing=9.5"] if (problem, dim) == ("mock-holt", 3) else []
    cfg = _config(problem, None if problem in ("ring", "taylor", "detonation-1d", "tnt-cube") else dim, items)
    est = api.estimate(cfg)
    assert check_fits(est) is None or "warning" in check_fits(est)
    assert est.n_particles > 0
