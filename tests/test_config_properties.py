"""Property-based tests (hypothesis) of the config parser and unit handling."""

import math
import tomllib

import pytest
from hypothesis import given, settings, strategies as st

from jaxsph import api
from jaxsph import config as C
from jaxsph import units as U

FINITE = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e12, max_value=1e12)
from jaxsph.problems.panov import SCHEMA  # noqa: E402
FAST = settings(max_examples=60, deadline=None)


@FAST
@given(FINITE)
def test_a_plain_number_a_bare_string_and_a_unit_string_agree(x):
    key = SCHEMA["flyer.velocity"]  # documented unit m/s; internal cm/µs = 1e4 m/s
    vals = [C.resolve_key("flyer.velocity", key, v) for v in (x, repr(x), f"{x!r} m/s", f"{x / 1000!r} km/s")]
    for v in vals:
        assert v == pytest.approx(x * 1e-4, rel=1e-12, abs=1e-300)


@FAST
@given(st.sampled_from(["nan", "inf", "-inf", "NaN", "+inf"]), st.sampled_from(["", " m/s", " km/s", " mm"]))
def test_non_finite_values_are_refused_with_one_message(word, unit):
    for v in (word + unit, float(word.lower().replace("+", ""))):
        with pytest.raises(C.ConfigError, match="not a finite number"):
            C.resolve_key("flyer.velocity", SCHEMA["flyer.velocity"], v)


@FAST
@given(st.floats(min_value=1e-6, max_value=1e6), st.sampled_from([("mm", 0.1), ("cm", 1.0), ("m", 100.0),
                                                                  ("um", 1e-4)]))
def test_length_units(x, unit):
    name, factor = unit
    assert U.parse_quantity(f"{x!r} {name}", "length") == pytest.approx(x * factor, rel=1e-12)


@FAST
@given(FINITE)
def test_parse_set_reads_toml_literals(x):
    path, v = C.parse_set(f"flyer.velocity={x!r}")
    assert path == "flyer.velocity" and v == x
    path, v = C.parse_set(f'flyer.velocity="{x!r} m/s"')
    assert v == f"{x!r} m/s"


@FAST
@given(st.floats(min_value=1.0, max_value=2000.0), st.floats(min_value=0.5, max_value=50.0),
       st.integers(min_value=1, max_value=40))
def test_toml_round_trip(v, t, n):
    cfg = api.config_for("panov", flyer__velocity=v, target__thickness=f"{t!r} mm", extrusion__n_transverse=n)
    text = api.config_toml(cfg)
    raw = tomllib.loads(text)
    assert raw.pop("problem") == "panov"
    back = api.config_for("panov")
    for path, val in C.flatten(raw).items():
        back = api.set_config(back, path, val)
    a, b = api.resolve_config(cfg), api.resolve_config(back)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k] == b[k] or (isinstance(a[k], float) and math.isclose(a[k], b[k], rel_tol=1e-15)), k


@FAST
@given(st.text(min_size=1, max_size=30))
def test_any_set_string_is_accepted_or_a_one_line_config_error(text):
    try:
        path, v = C.parse_set(text)
        cfg = api.set_config(api.config_for("panov"), path, v)
        api.resolve_config(cfg)
    except C.ConfigError as e:
        assert "\n" not in str(e)
