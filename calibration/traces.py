"""Measured and simulated stress traces: loading, validation, writing.

A :class:`Trace` is one stress history: time in µs and longitudinal stress in
GPa (compression positive), whatever units the file used.  :func:`load_trace`
reads

* a CSV file with a ``time_<unit>`` column and a ``stress_<unit>`` column
  (``time_us,stress_GPa`` is the canonical form, the one
  :func:`write_trace_csv` writes); units may also be written ``time (ns)`` or
  ``stress [MPa]``.  Comment lines ``# key = value`` go into ``Trace.meta``;
* jaxsph's ``gauges.csv`` (header ``time_us,<gauge>_<unit>,...``, see
  :mod:`jaxsph.output.writer`), the gauge chosen with ``column=`` (default ``pmma_3``);
* an HDF5 file with 1-D datasets ``time_<unit>`` and ``stress_<unit>`` (or the
  dataset named by ``column``), or jaxsph's ``result.h5`` (dataset ``time``
  and group ``gauges``, each with a ``units`` attribute).

Every problem raises :class:`TraceError` with a one-line message naming the
file, the line (CSV) or sample (HDF5) and what is wrong, including the usual
unit slips (MPa or kbar written as GPa, ns or s written as µs).
"""

from __future__ import annotations

import dataclasses
import os
import re

import numpy as np

__all__ = ["Trace", "TraceError", "load_trace", "write_trace_csv", "TIME_UNITS", "STRESS_UNITS",
           "MIN_SAMPLES", "MIN_WINDOW_SAMPLES", "MIN_SIGNAL_FRACTION", "check_signal_and_arrival",
           "check_window"]

#: multiply a time in this unit by the factor to get µs
TIME_UNITS = {"s": 1e6, "ms": 1e3, "us": 1.0, "µs": 1.0, "μs": 1.0, "ns": 1e-3, "ps": 1e-6}
#: multiply a stress in this unit by the factor to get GPa
STRESS_UNITS = {"Pa": 1e-9, "kPa": 1e-6, "MPa": 1e-3, "GPa": 1.0, "bar": 1e-4, "kbar": 0.1,
                "Mbar": 100.0}
#: fewest samples a trace may have
MIN_SAMPLES = 10
#: fewest measured samples inside a fit window (:func:`check_window`): the
#: pull-back and the reload of a spall signal are each a few hundred ns wide,
#: so over the default 3.4 µs window this is a sample every ~70 ns or finer, and
#: the Laplace error bars (noise variance from ``m − p`` residuals, p ≤ 3) rest
#: on many more residuals than parameters
MIN_WINDOW_SAMPLES = 50
#: a trace whose largest compressive stress is below this fraction of the
#: plateau expected for the impact holds no signal (:func:`check_signal_and_arrival`)
MIN_SIGNAL_FRACTION = 0.1
# plausibility limits for the unit checks (plate impact: µs-long records, < 200 GPa)
_MAX_STRESS_GPA = 200.0
_SPAN_US = (1e-3, 1e3)
_DEFAULT_GAUGE = "pmma_3"
_EXPECTED = ("expected 'time_us' (or time_ns, time_s) and 'stress_GPa' (or stress_MPa, "
             "stress_kbar, stress_Pa) or a gauge column such as 'pmma_3_GPa'")


class TraceError(ValueError):
    """A trace file is unreadable, incomplete, or its values or units are implausible."""


@dataclasses.dataclass(eq=False)
class Trace:
    """One stress history.

    Attributes
    ----------
    time_us : ndarray [T]
        Time in µs, strictly increasing (time zero is the file's).
    stress_GPa : ndarray [T]
        Longitudinal stress in GPa, compression positive.
    meta : dict
        Header key/values: ``# key = value`` lines of a CSV (values as
        strings) or the root attributes of an HDF5 file.
    source : str
        Where the data came from, ``"<path>:<column or dataset>"``.
    """

    time_us: np.ndarray
    stress_GPa: np.ndarray
    meta: dict
    source: str

    def __len__(self):
        return len(self.time_us)


# --------------------------------------------------------------------------
# Column names and units
# --------------------------------------------------------------------------

_BRACKET = re.compile(r"^(.+?)\s*[\[(]\s*([^\])]+?)\s*[\])]$")
# jaxsph's non-stress gauge units (io.gauge_units); "1" is left out: it clashes with "pmma_1"
_OTHER_UNITS = {"m/s", "mm", "g/cc", "GJ/m3"}


def _split_unit(name):
    """``'pmma_3_GPa' -> ('pmma_3', 'GPa')``, ``'time (ns)' -> ('time', 'ns')``,
    ``'pmma_3' -> ('pmma_3', None)``."""
    m = _BRACKET.match(name.strip())
    if m:
        return m.group(1).strip(), m.group(2)
    if "_" in name:
        base, suffix = name.rsplit("_", 1)
        if suffix in TIME_UNITS or suffix in STRESS_UNITS or suffix in _OTHER_UNITS:
            return base, suffix
    return name.strip(), None


def _is_time(base):
    return base.lower() in ("time", "t")


def _unit(kind, col, from_name, given, table, hint, where):
    """Resolve the unit of a column from its name and the caller's override."""
    if given is not None and given not in table:
        raise TraceError(f"{where}: unknown {kind} unit {given!r}; known: {', '.join(table)}")
    if from_name is not None and from_name not in table:
        raise TraceError(f"{where}: column {col!r} has unit {from_name!r}, not a {kind} unit "
                         f"({', '.join(table)})")
    if from_name is not None and given is not None and from_name != given:
        raise TraceError(f"{where}: column {col!r} says {from_name!r} but {kind}_unit={given!r}")
    unit = from_name or given
    if unit is None:
        raise TraceError(f"{where}: column {col!r} has no unit; name it {hint} "
                         f"or pass {kind}_unit=")
    return unit


def _choose(names, column, where, parts=None):
    """Pick (time column, stress column) among ``names`` (file order);
    ``parts[name] = (base, unit or None)``, default from the names."""
    parts = parts or {n: _split_unit(n) for n in names}
    times = [n for n in names if _is_time(parts[n][0])]
    if not times:
        raise TraceError(f"{where}: no time column; found {list(names)}; {_EXPECTED}")
    if len(times) > 1:
        raise TraceError(f"{where}: several time columns {times}; keep one")
    data = [n for n in names if n != times[0]]
    stressy = [n for n in data if parts[n][1] in STRESS_UNITS
               or (parts[n][1] is None and parts[n][0].lower() == "stress")]
    if column is not None:
        hits = [n for n in data if column in (n, parts[n][0])]
        if not hits:
            raise TraceError(f"{where}: no column {column!r}; found {list(names)}; "
                             f"stress columns there: {stressy or 'none'}")
        return times[0], hits[0]
    for want in ("stress", _DEFAULT_GAUGE):
        hits = [n for n in stressy if parts[n][0].lower() == want]
        if hits:
            return times[0], hits[0]
    if len(stressy) == 1:
        return times[0], stressy[0]
    if not stressy:
        raise TraceError(f"{where}: no stress column; found {list(names)}; {_EXPECTED}")
    raise TraceError(f"{where}: several stress columns {stressy} and no 'stress' or "
                     f"'{_DEFAULT_GAUGE}'; choose one with column=")


# --------------------------------------------------------------------------
# Validation (shared by the CSV and HDF5 readers)
# --------------------------------------------------------------------------

def _validate(path, t_raw, s_raw, tu, su, pos):
    """Check and convert to µs and GPa; ``pos(i)`` names sample ``i`` ('line 7')."""
    n = len(t_raw)

    def loc(i):
        return f"{path}, {pos(i)}"

    if n < MIN_SAMPLES:
        raise TraceError(f"{path}: only {n} sample{'' if n == 1 else 's'}; need at least {MIN_SAMPLES}")
    for arr, what in ((t_raw, "time"), (s_raw, "stress")):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise TraceError(f"{loc(bad[0])}: non-finite {what} value {float(arr[bad[0]])}")
    dt = np.diff(t_raw)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = bad[0] + 1
        raise TraceError(f"{loc(i)}: time not strictly increasing ({t_raw[i - 1]:.9g} {tu} "
                         f"then {t_raw[i]:.9g} {tu})")
    t = t_raw * TIME_UNITS[tu]
    s = s_raw * STRESS_UNITS[su]
    span = t[-1] - t[0]
    if not _SPAN_US[0] <= span <= _SPAN_US[1]:
        if TIME_UNITS[tu] == 1.0:
            guess, col = ("ns", "time_ns") if span > _SPAN_US[1] else ("s", "time_s")
            raise TraceError(f"{path}: time span {span:.6g} µs ({pos(0)} to {pos(n - 1)}): "
                             f"looks like {guess}, not µs — name the column {col}")
        raise TraceError(f"{path}: time span {span:.6g} µs after converting from {tu}: outside "
                         f"{_SPAN_US[0]:g}..{_SPAN_US[1]:g} µs; check the time unit")
    k = int(np.argmax(np.abs(s)))
    if abs(s[k]) > _MAX_STRESS_GPA:
        if su == "GPa":
            raise TraceError(f"{loc(k)}: stress values up to {s_raw[k]:.6g}: looks like MPa or "
                             f"kbar, not GPa — name the column stress_MPa/stress_kbar")
        raise TraceError(f"{loc(k)}: stress values up to {s[k]:.6g} GPa after converting from "
                         f"{su}: above {_MAX_STRESS_GPA:g} GPa; check the stress unit")
    return t, s


def _arrival_np(t, y, level):
    """First time ``y`` reaches ``level``, linear between samples (``t[0]`` if at once)."""
    k = int(np.argmax(y >= level))
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1]))


def check_signal_and_arrival(trace: Trace, expected_plateau_GPa: float, arrival_range_us, frac: float = 0.2,
                             min_signal_fraction: float = MIN_SIGNAL_FRACTION) -> float:
    """Refuse a trace without a signal or with its arrival where the model cannot meet it.

    Cheap checks before any simulation, on a trace :func:`load_trace` accepted:

    * a signal: the largest compressive stress is at least
      ``min_signal_fraction`` of ``expected_plateau_GPa`` (an all-zero column,
      a tension-positive sign convention or the wrong column fail here);
    * the arrival, the first time the stress reaches ``frac`` of its maximum
      (the arrival of :func:`calibration.loss.default_window`), lies in
      ``arrival_range_us`` (µs, measured time).

    Returns the arrival (µs); raises :class:`TraceError` naming the source.
    """
    t, y = trace.time_us, trace.stress_GPa
    k = int(np.argmax(y))
    peak = float(y[k]) + 0.0  # no "-0"
    need = min_signal_fraction * expected_plateau_GPa
    if not peak >= need:
        raise TraceError(f"{trace.source}: no signal: the largest compressive stress is {peak:.3g} GPa "
                         f"(at {t[k]:.6g} us), below {min_signal_fraction:.0%} of the {expected_plateau_GPa:.3g} GPa "
                         f"plateau expected for this impact ({need:.3g} GPa); an empty column, the wrong column, "
                         f"or tension counted positive (compression must be positive)?")
    ta = _arrival_np(t, y, frac * peak)
    lo, hi = (float(x) for x in arrival_range_us)
    if not lo <= ta <= hi:
        raise TraceError(f"{trace.source}: the wave arrives at {ta:.6g} us ({frac:.0%} of the peak), outside "
                         f"{lo:g}..{hi:g} us, where the model's arrival can be met within the time-shift bounds; "
                         f"put the trace's time zero near the impact")
    return ta


def check_window(trace: Trace, window, min_samples: int = MIN_WINDOW_SAMPLES):
    """Refuse a fit window (measured time, µs) that the trace does not cover
    (to half a sample spacing) or that holds fewer than ``min_samples``
    samples (see :data:`MIN_WINDOW_SAMPLES` for why); :class:`TraceError`."""
    t = trace.time_us
    w0, w1 = (float(x) for x in window)
    tol = 0.5 * float(np.median(np.diff(t)))
    if w0 < t[0] - tol or w1 > t[-1] + tol:
        raise TraceError(f"{trace.source}: the fit window {w0:.6g}..{w1:.6g} us is not inside the trace "
                         f"({t[0]:.6g}..{t[-1]:.6g} us); the trace must cover it (a shorter --window-after "
                         f"moves its end)")
    n = int(np.count_nonzero((t >= w0) & (t <= w1)))
    if n < min_samples:
        raise TraceError(f"{trace.source}: only {n} samples in the fit window {w0:.6g}..{w1:.6g} us; need at "
                         f"least {min_samples} (a sample every {1e3 * (w1 - w0) / min_samples:.0f} ns or finer: "
                         f"the pull-back and the reload are a few hundred ns wide, and the error bars need many "
                         f"more residuals than parameters)")
    return n


# --------------------------------------------------------------------------
# Readers
# --------------------------------------------------------------------------

def load_trace(path, column=None, time_unit=None, stress_unit=None) -> Trace:
    """Read a stress trace from CSV or HDF5 (format from the file's signature).

    Parameters
    ----------
    path : str or os.PathLike
        CSV (``time_us,stress_GPa``, any unit-suffixed variant, or jaxsph's
        ``gauges.csv``) or HDF5 (``time_us``/``stress_GPa`` datasets, or
        jaxsph's ``result.h5``).
    column : str, optional
        Stress column or dataset, with or without its unit suffix (``"pmma_1"``
        or ``"pmma_1_GPa"``; in HDF5 also ``"gauges/pmma_1"``).  Default: the
        ``stress`` column, else the ``pmma_3`` gauge, else the only stress
        column.
    time_unit, stress_unit : str, optional
        Units for columns whose name carries none (``"ns"``, ``"MPa"``...); an
        override that contradicts the name is an error.

    Returns
    -------
    Trace
        Time in µs, stress in GPa.

    Raises
    ------
    TraceError
        Missing or ambiguous columns, fewer than ``MIN_SAMPLES`` samples,
        non-finite values, time not strictly increasing, implausible units.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    if os.path.isdir(path):
        raise TraceError(f"{path}: is a directory, not a trace file")
    import h5py  # only needed here; keeps the CSV path light

    try:
        if h5py.is_hdf5(path):
            return _load_h5(path, column, time_unit, stress_unit)
        return _load_csv(path, column, time_unit, stress_unit)
    except UnicodeDecodeError as e:
        raise TraceError(f"{path}: not a text (CSV) file nor HDF5 (undecodable byte at offset {e.start})") from None
    except OSError as e:
        raise TraceError(f"{path}: cannot read it ({e.strerror or e})") from None


def _load_csv(path, column, time_unit, stress_unit):
    meta, header, rows = {}, None, []
    with open(path, encoding="utf-8-sig") as f:
        for lineno, raw in enumerate(f, 1):
            line = raw.strip()
            if not line:
                continue
            if line.startswith("#"):
                key, eq, value = line[1:].partition("=")
                if eq:
                    meta[key.strip()] = value.strip()
                continue
            fields = [x.strip() for x in line.split(",")]
            if header is None:
                header = (lineno, fields)
            else:
                rows.append((lineno, fields))
    if header is None:
        raise TraceError(f"{path}: no header line; {_EXPECTED}")
    hline, names = header
    where = f"{path}, line {hline}"
    if len(set(names)) != len(names):
        raise TraceError(f"{where}: repeated column names in {names}")
    tcol, scol = _choose(names, column, where)
    tu = _unit("time", tcol, _split_unit(tcol)[1], time_unit, TIME_UNITS, "time_us/time_ns/time_s",
               where)
    su = _unit("stress", scol, _split_unit(scol)[1], stress_unit, STRESS_UNITS,
               "stress_GPa/stress_MPa/stress_kbar", where)
    it, js = names.index(tcol), names.index(scol)
    t_raw = np.empty(len(rows))
    s_raw = np.empty(len(rows))
    for r, (lineno, fields) in enumerate(rows):
        if len(fields) != len(names):
            raise TraceError(f"{path}, line {lineno}: {len(fields)} fields, the header "
                             f"(line {hline}) has {len(names)}")
        for arr, j, col in ((t_raw, it, tcol), (s_raw, js, scol)):
            try:
                arr[r] = float(fields[j])
            except ValueError:
                raise TraceError(f"{path}, line {lineno}: cannot read {fields[j]!r} in column "
                                 f"{col!r} as a number") from None
    lines = [ln for ln, _ in rows]
    t, s = _validate(path, t_raw, s_raw, tu, su, lambda i: f"line {lines[i]}")
    return Trace(t, s, meta, f"{path}:{scol}")


def _attr_str(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def _py(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _load_h5(path, column, time_unit, stress_unit):
    import h5py

    with h5py.File(path, "r") as f:
        meta = {k: _py(v) for k, v in f.attrs.items()}
        # 1-D datasets at the root and in 'gauges' (jaxsph's result.h5)
        dsets = {}
        for grp_name in ("", "gauges"):
            grp = f.get(grp_name) if grp_name else f
            if not isinstance(grp, h5py.Group):
                continue
            for k, obj in grp.items():
                if isinstance(obj, h5py.Dataset) and obj.ndim == 1:
                    dsets[f"{grp_name}/{k}" if grp_name else k] = obj
        # match on the dataset's own name: 'gauges/pmma_3' -> 'pmma_3'; allow full path too
        short = {k: k.rsplit("/", 1)[-1] for k in dsets}
        col = column
        if column is not None and column in dsets:
            col = short[column]
        names = list(short.values())
        if len(set(names)) != len(names):
            raise TraceError(f"{path}: repeated dataset names {sorted(dsets)}")
        where = f"{path}"
        full = {v: k for k, v in short.items()}

        def parts_of(name):
            base, u = _split_unit(name)
            ds = dsets[full[name]]
            if u is None and "units" in ds.attrs:
                u = _attr_str(ds.attrs["units"])
            return base, u

        parts = {n: parts_of(n) for n in names}
        tname, sname = _choose(names, col, where, parts)
        td, sd = dsets[full[tname]], dsets[full[sname]]
        tu = _unit("time", full[tname], parts[tname][1], time_unit, TIME_UNITS,
                   "time_us/time_ns/time_s (or give it a 'units' attribute)", where)
        su = _unit("stress", full[sname], parts[sname][1], stress_unit, STRESS_UNITS,
                   "stress_GPa/stress_MPa/stress_kbar (or give it a 'units' attribute)", where)
        t_raw = np.asarray(td[()], float)
        s_raw = np.asarray(sd[()], float)
    if len(t_raw) != len(s_raw):
        raise TraceError(f"{path}: {full[tname]!r} has {len(t_raw)} samples but "
                         f"{full[sname]!r} has {len(s_raw)}")
    t, s = _validate(path, t_raw, s_raw, tu, su,
                     lambda i: f"sample {i} of {full[sname]!r}")
    return Trace(t, s, meta, f"{path}:{full[sname]}")


# --------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------

def write_trace_csv(path, time_us, stress_GPa, header=None):
    """Write a trace as ``# key = value`` lines then ``time_us,stress_GPa`` rows.

    Parameters
    ----------
    path : str or os.PathLike
    time_us, stress_GPa : array_like [T]
        Time (µs) and stress (GPa, compression positive); written with 17
        significant digits, so :func:`load_trace` gives back the same floats.
    header : dict, optional
        Written as ``# key = value`` (values through ``str``); keys may not
        contain ``=``, keys and values no line breaks.
    """
    t = np.asarray(time_us, float)
    s = np.asarray(stress_GPa, float)
    if t.ndim != 1 or t.shape != s.shape:
        raise ValueError(f"time_us {t.shape} and stress_GPa {s.shape} must be 1-D of equal length")
    lines = []
    for k, v in (header or {}).items():
        k, v = str(k).strip(), str(v).strip()
        if "=" in k or "\n" in k or "\n" in v or "\r" in k or "\r" in v or not k:
            raise ValueError(f"header entry {k!r}: key must be non-empty without '=', "
                             f"key and value without line breaks")
        lines.append(f"# {k} = {v}\n")
    lines.append("time_us,stress_GPa\n")
    lines.extend(f"{a:.17g},{b:.17g}\n" for a, b in zip(t, s))
    with open(path, "w", encoding="utf-8") as f:
        f.writelines(lines)
    return os.fspath(path)
