"""Tests for jaxsph.units: conversions, dimension checks, error messages, formatting."""

import math
import re

import numpy as np
import pytest

from jaxsph import units
from jaxsph.units import (
    DIMENSIONS,
    DISPLAY_UNIT,
    INTERNAL_UNIT,
    UnitError,
    format_quantity,
    parse_quantity,
)


@pytest.mark.parametrize(
    "text, dimension, expected",
    [
        ("304 m/s", "velocity", 0.0304),
        ("1.2 GPa", "stress", 0.012),
        ("1.2 GPa", "pressure", 0.012),
        ("0.05 mm", "length", 0.005),
        ("8924 kg/m^3", "density", 8.924),
        ("8924 kg/m**3", "density", 8.924),
        ("8924 kg m^-3", "density", 8.924),
        ("8.924 g/cc", "density", 8.924),
        ("8.924 g/cm^3", "density", 8.924),
        ("17.5 um", "length", 1.75e-3),
        ("17.5 µm", "length", 1.75e-3),
        ("17.5um", "length", 1.75e-3),
        ("1 J", "energy", 1e-5),
        ("1 Mbar*cm^3", "energy", 1.0),
        ("10 us", "time", 10.0),
        ("10 ns", "time", 0.01),
        ("1 s", "time", 1e6),
        ("1e-3 Mbar", "stress", 1e-3),
        ("10 kbar", "stress", 0.01),
        ("1e5 Pa", "stress", 1e-6),
        ("300 K", "temperature", 300.0),
        ("0.3", "velocity", 0.3),
        ("  2.5  ", "dimensionless", 2.5),
        ("3 km/s", "velocity", 0.3),
        ("1 Mbar*cm^3/g", "specific_energy", 1.0),
        ("1e8 J/kg", "specific_energy", 1.0),
        ("385 J/(kg*K)", "specific_heat", 3.85e-6),
        ("385 J/kg/K", "specific_heat", 3.85e-6),
        ("1e6 1/s", "rate", 1.0),
        ("2 mm^2", "area", 0.02),
        ("10 1/mm", "inverse_length", 100.0),
        ("1 GPa", "energy_density", 0.01),
        ("2 g", "mass", 2.0),
        ("1 kg", "mass", 1000.0),
    ],
)
def test_conversions(text: str, dimension: str, expected: float) -> None:
    assert parse_quantity(text, dimension) == pytest.approx(expected, rel=1e-12)


def test_constants() -> None:
    assert 304 * units.m_per_s == pytest.approx(0.0304)
    assert 1.2 * units.GPa == pytest.approx(0.012)
    assert 8924 * units.kg_per_m3 == pytest.approx(8.924)
    assert units.J == pytest.approx(1e-5)
    assert units.Pa * 1e11 == pytest.approx(units.Mbar)
    assert units.km_per_s == pytest.approx(0.1)
    assert units.cm_per_us == units.g_per_cc == units.K == 1.0
    assert units.ms == pytest.approx(1e3) and units.s == pytest.approx(1e6)


@pytest.mark.parametrize("value", [0.0304, 3, -2.5, np.float64(1.5), np.int32(4)])
def test_plain_numbers_pass_through(value) -> None:
    out = parse_quantity(value, "velocity", "flyer.velocity")
    assert out == float(value) and type(out) is float


@pytest.mark.parametrize("value", [True, False, np.bool_(True)])
def test_bools_rejected(value) -> None:
    with pytest.raises(UnitError, match="flyer.velocity: .*got boolean"):
        parse_quantity(value, "velocity", "flyer.velocity")


@pytest.mark.parametrize("value", [None, [1.0], {"v": 1}])
def test_other_types_rejected(value) -> None:
    with pytest.raises(UnitError, match="flyer.velocity"):
        parse_quantity(value, "velocity", "flyer.velocity")


def test_wrong_dimension_message() -> None:
    with pytest.raises(UnitError) as info:
        parse_quantity("3 mm", "velocity", "flyer.velocity")
    msg = str(info.value)
    assert msg == 'flyer.velocity: "3 mm" has dimension length, expected velocity (e.g. "304 m/s")'
    assert "\n" not in msg
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    "text, dimension, given",
    [
        ("1.2 GPa", "density", "stress"),
        ("8924 kg/m^3", "stress", "density"),
        ("5 m/s^2", "velocity", "acceleration"),
        ("5 m*s", "velocity", "L^1 T^1"),
    ],
)
def test_wrong_dimension_names(text: str, dimension: str, given: str) -> None:
    with pytest.raises(UnitError, match=re.escape(f"has dimension {given}, expected {dimension}")):
        parse_quantity(text, dimension, "mat.x")


def test_unknown_unit_message() -> None:
    with pytest.raises(UnitError) as info:
        parse_quantity("3 furlongs/s", "velocity", "flyer.velocity")
    msg = str(info.value)
    assert msg.startswith('flyer.velocity: "3 furlongs/s"')
    assert "unknown unit 'furlongs'" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("text", ["abc", "m/s", "3 m/", "3 (m/s", "3 m^x", "3 m$"])
def test_malformed(text: str) -> None:
    with pytest.raises(UnitError, match="k.v"):
        parse_quantity(text, "velocity", "k.v")


def test_unknown_dimension() -> None:
    with pytest.raises(UnitError, match="unknown dimension 'speed'"):
        parse_quantity(1.0, "speed")


def test_no_key_prefix() -> None:
    with pytest.raises(UnitError) as info:
        parse_quantity("3 mm", "velocity")
    assert str(info.value).startswith('"3 mm" has dimension length')


def test_tables_cover_all_dimensions() -> None:
    assert set(INTERNAL_UNIT) == set(DIMENSIONS) == set(DISPLAY_UNIT)
    assert INTERNAL_UNIT["velocity"] == "cm/us"
    assert INTERNAL_UNIT["stress"] == "Mbar"
    assert INTERNAL_UNIT["length"] == "cm"
    assert INTERNAL_UNIT["density"] == "g/cm^3"
    assert INTERNAL_UNIT["time"] == "us"
    # Every internal-unit string parses to factor 1 with the right dimension.
    for dim, unit in INTERNAL_UNIT.items():
        assert parse_quantity(f"1 {unit}", dim) == pytest.approx(1.0, rel=1e-12), dim


def test_format_examples() -> None:
    assert format_quantity(0.0304, "velocity") == "304 m/s"
    assert format_quantity(0.012, "stress") == "1.2 GPa"
    assert format_quantity(0.005, "length") == "0.05 mm"
    assert format_quantity(8.924, "density") == "8.924 g/cc"
    assert format_quantity(10.0, "time") == "10 us"
    assert format_quantity(0.3, "dimensionless") == "0.3"


@pytest.mark.parametrize("dimension", sorted(DIMENSIONS))
@pytest.mark.parametrize("value", [0.0304, 1.0, 7.25e-7, -3.5e4])
def test_format_round_trip(dimension: str, value: float) -> None:
    text = format_quantity(value, dimension, digits=15)
    assert parse_quantity(text, dimension) == pytest.approx(value, rel=1e-13)
    short = format_quantity(value, dimension)
    assert parse_quantity(short, dimension) == pytest.approx(value, rel=1e-5)


def test_format_non_finite() -> None:
    assert format_quantity(math.inf, "velocity") == "inf m/s"
