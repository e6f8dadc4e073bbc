"""What `jaxsph fit` (calibration.fit_spall) refuses, before any simulation,
and what fit.json says about the outcome: one ``error: ...`` line and exit
status 2 for every bad trace; ``converged`` and its ``reason`` for a fit that
ran.  The bad traces are cut from ``calibration/data/panov_synthetic.csv``."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from calibration import fit_spall
from calibration.traces import MIN_WINDOW_SAMPLES, load_trace

DATA = os.path.join(os.path.dirname(__file__), "..", "calibration", "data", "panov_synthetic.csv")


@pytest.fixture(scope="module")
def synthetic():
    tr = load_trace(DATA)
    return tr.time_us, tr.stress_GPa


def _write(path, t, y, header="time_us,stress_GPa"):
    with open(path, "w") as f:
        f.write(header + "\n" + "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(t, y)))
    return path


def _nan_at(y, i):
    y = y.copy()
    y[i] = np.nan
    return y


def _repeat_time(t, i):
    t = t.copy()
    t[i] = t[i - 2]
    return t


# name -> (make (t, y) from the synthetic trace, extra options, words the error must hold)
# data rows start on line 2 (line 1 is the header): sample i is line i + 2
BAD = {
    "all-zero stress": (lambda t, y: (t, 0.0 * y), [],
                        ["no signal", "largest compressive stress is 0 GPa", "below 10% of the 0.729 GPa plateau"]),
    "arrival at 100 us": (lambda t, y: (t + 97.2, y), [],
                          ["the wave arrives at 99.99", "outside -1..4.5 us", "time-shift bounds"]),
    "10 rows over 0.02 us": (lambda t, y: (t[1500:1510], y[1500:1510]), [],
                             ["fit window 2.5..5.9 us is not inside the trace (3..3.018 us)"]),
    "NaN in a row": (lambda t, y: (t, _nan_at(y, 1234)), [], ["line 1236: non-finite stress value nan"]),
    "one row": (lambda t, y: (t[:1], y[:1]), [], ["only 1 sample; need at least 10"]),
    "time not increasing": (lambda t, y: (_repeat_time(t, 700), y), [],
                            ["line 702: time not strictly increasing (1.398 us then 1.396 us)"]),
    "trace ends inside the window": (lambda t, y: (t[t < 4.0], y[t < 4.0]), [],
                                     ["fit window 2.29483..5.69483 us is not inside the trace"]),
    "window past the trace's end": (lambda t, y: (t, y), ["--window-after", "15"],
                                    ["fit window 2.29483..17.7948 us is not inside the trace (2.22045e-16..7.7 us)"]),
    "too few samples in the window": (lambda t, y: (t[::60], y[::60]), [],
                                      ["only 28 samples in the fit window", f"need at least {MIN_WINDOW_SAMPLES}"]),
    "no stress column": (lambda t, y: (t, y), ["HEADER:time_us,velocity_m_s"], ["no stress column"]),
}


@pytest.fixture
def no_simulation(monkeypatch):
    """Any simulation (the model's build and pre-run, a plain run) fails the test."""
    def boom(*a, **k):
        raise AssertionError("a simulation was started")

    monkeypatch.setattr(fit_spall, "SpallModel", boom)
    monkeypatch.setattr(fit_spall.api, "build", boom)
    monkeypatch.setattr(fit_spall.api, "simulate", boom)


def _one_line_error(capsys, rc):
    cap = capsys.readouterr()
    assert rc == 2, cap.err
    assert cap.err.startswith("error: ") and cap.err.count("\n") == 1, cap.err
    assert "Traceback" not in cap.err + cap.out, cap.err
    return cap.err


@pytest.mark.parametrize("name", list(BAD))
def test_bad_trace_is_one_error_line_before_any_simulation(name, synthetic, tmp_path, capsys, no_simulation):
    make, extra, words = BAD[name]
    header = "time_us,stress_GPa"
    if extra and extra[0].startswith("HEADER:"):
        header, extra = extra[0][len("HEADER:"):], extra[1:]
    path = _write(tmp_path / "bad.csv", *make(*synthetic), header=header)
    out = tmp_path / "fit"
    err = _one_line_error(capsys, fit_spall.main(["--trace", str(path), "--out", str(out)] + extra))
    assert "bad.csv" in err, err  # names the file
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()  # nothing left behind


def test_unreadable_and_missing_traces(tmp_path, capsys, no_simulation):
    binary = tmp_path / "binary.csv"
    binary.write_bytes(bytes(range(256)) * 4)
    err = _one_line_error(capsys, fit_spall.main(["--trace", str(binary), "--out", str(tmp_path / "o")]))
    assert "binary.csv: not a text (CSV) file nor HDF5" in err
    err = _one_line_error(capsys, fit_spall.main(["--trace", str(tmp_path), "--out", str(tmp_path / "o")]))
    assert "is a directory" in err
    err = _one_line_error(capsys, fit_spall.main(["--trace", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]))
    assert "none.csv" in err and "no such file" in err


@pytest.mark.parametrize("args,words", [
    (["--max-iter", "0"], "--max-iter = 0: expected at least 1"),
    (["--params", ","], "--params is empty"),
    (["--landscape", "-1"], "--landscape = -1"),
])
def test_bad_options_are_refused_before_any_simulation(args, words, tmp_path, capsys, no_simulation):
    err = _one_line_error(capsys, fit_spall.main(["--trace", DATA, "--out", str(tmp_path / "o")] + args))
    assert words in err


class _ArrivalOnly:
    """A stand-in for SpallModel's pre-run: the pulse arrives at 3.1 µs (the
    1-D model's, to 0.02 µs)."""

    def __init__(self, cfg, t_split, t_end):
        self.t_pre = np.linspace(0.0, t_split, 351)
        self.y_pre = np.clip((self.t_pre - 3.1) / 0.05, 0.0, 1.0)


def test_arrival_the_shift_bounds_cannot_reach_is_refused_before_the_fit(synthetic, tmp_path, capsys, monkeypatch):
    """An arrival inside the loose range checked before any simulation (4.29 µs)
    but 1.18 µs after the model's (3.11 µs at 20 % of the measured peak):
    refused once the model's arrival is known, before the fit (the pre-run
    here a stand-in)."""
    t, y = synthetic
    path = _write(tmp_path / "late.csv", t + 1.5, y)
    monkeypatch.setattr(fit_spall, "SpallModel", _ArrivalOnly)
    err = _one_line_error(capsys, fit_spall.main(["--trace", str(path), "--out", str(tmp_path / "o")]))
    assert "late.csv" in err and "measured arrival at 4.2948 us needs a time shift of -1.1845 us" in err, err
    assert "outside the t_shift bounds -1..1 us" in err


def test_the_good_trace_passes_the_checks(no_simulation):
    """The shipped synthetic trace passes (the checks are not refusing everything):
    the window 0.5 µs before to 2.9 µs after the 20 %-of-peak arrival."""
    tr, window, ta = fit_spall.prepare_trace(DATA, fit_spall._model_config())
    assert ta == pytest.approx(2.7947, abs=1e-3)
    assert window == pytest.approx((ta - 0.5, ta + 2.9))
    assert len(tr) == 3851


# --- the outcome, without a simulation ---------------------------------------

def _res(theta, converged=True, reason="tolerance reached: test"):
    return {"theta": theta, "converged": converged, "reason": reason}


NAMES = ["spall_strength", "d_crit", "t_shift"]
INSIDE = {"spall_strength": 1.2, "d_crit": 0.007, "t_shift": 0.3}


def _unc(stderr, warning=None):
    return {"stderr": np.asarray(stderr, float), "warning": warning}


def test_outcome_converged_only_when_every_check_holds():
    oc = fit_spall.outcome(_res(INSIDE), _unc([0.1, 1e-3, 0.01]), NAMES)
    assert oc["converged"] and oc["reason"] == "tolerance reached: test" and oc["at_bounds"] == {}

    oc = fit_spall.outcome(_res(INSIDE, False, "max-iter reached: 1 iteration"), _unc([0.1, 1e-3, 0.01]), NAMES)
    assert not oc["converged"] and oc["reason"].startswith("max-iter reached")

    at = {**INSIDE, "spall_strength": 0.2005, "t_shift": 0.9999}
    oc = fit_spall.outcome(_res(at), _unc([0.1, 1e-3, 0.01]), NAMES)
    assert not oc["converged"]
    assert set(oc["at_bounds"]) == {"spall_strength", "t_shift"}
    assert oc["at_bounds"]["spall_strength"]["bound"] == "lower" and oc["at_bounds"]["t_shift"]["bound"] == "upper"
    assert "spall_strength at its lower bound 0.2 GPa" in oc["reason"]
    assert "t_shift at its upper bound 1 us" in oc["reason"]

    oc = fit_spall.outcome(_res(INSIDE), _unc([0.1, np.inf, 0.01], "no sensitivity to ['d_crit']"), NAMES)
    assert not oc["converged"] and oc["stderr_available"] == {"spall_strength": True, "d_crit": False, "t_shift": True}
    assert "error bars of d_crit not available: no sensitivity" in oc["reason"]

    oc = fit_spall.outcome(_res(INSIDE), None, NAMES, "jac and residuals must be finite")
    assert not oc["converged"] and not any(oc["stderr_available"].values())
    assert "not available: jac and residuals must be finite" in oc["reason"]


def test_fit_json_has_no_inf_or_nan():
    safe = fit_spall._json_safe({"a": [1.0, np.inf, np.float64(np.nan)], "b": np.asarray([[np.nan, 2.0]]), "c": "x"})
    assert safe == {"a": [1.0, None, None], "b": [[None, 2.0]], "c": "x"}
    json.dumps(safe, allow_nan=False)


class _Pulse:
    """A stand-in for SpallModel: a smooth pulse whose height and width are
    Σ and D_crit (no simulation), for the optimiser's stop rules."""

    time = np.linspace(0.0, 8.0, 801)

    def trace_and_overflow(self, mp):
        t = jnp.asarray(self.time)
        y = mp["spall_strength"] * jnp.exp(-(((t - 3.0) / (50.0 * mp["d_crit"])) ** 2))
        return y, jnp.asarray(False)

    def trace(self, mp):
        return self.trace_and_overflow(mp)[0]


def _pulse_problem():
    m = _Pulse()
    t = np.linspace(0.5, 7.5, 701)
    y = np.asarray(m.trace({"spall_strength": 1.2, "d_crit": 0.007}))
    y = np.interp(t + 0.1, m.time, y) + 0.01 * np.random.default_rng(0).standard_normal(t.size)
    return fit_spall.Fit(m, t, y, NAMES, window=(1.5, 5.5))


@pytest.mark.parametrize("optimizer", ["lbfgs", "lm"])
def test_fit_says_whether_it_reached_the_tolerance(optimizer):
    """The same problem: converged by the tolerance when allowed enough
    iterations, not converged ("max-iter reached") when stopped after one
    (L-BFGS stopped after one: the real fit below; each L-BFGS fit compiles
    its step anew, ~5 s)."""
    init = {"spall_strength": 1.0, "d_crit": 0.008, "t_shift": 0.05}
    with jax.numpy_dtype_promotion("standard"):  # optax's L-BFGS mixes int32 and int64 (see test_calibration_fit)
        full = fit_spall.fit(_pulse_problem(), init, optimizer=optimizer, max_iter=60, log=lambda *a: None)
        one = (fit_spall.fit(_pulse_problem(), init, optimizer=optimizer, max_iter=1, log=lambda *a: None)
               if optimizer == "lm" else None)
    assert full["converged"] and full["reason"].startswith("tolerance reached"), full["reason"]
    assert full["theta"]["spall_strength"] == pytest.approx(1.2, rel=0.02)
    assert full["theta"]["t_shift"] == pytest.approx(0.1, abs=0.01)
    if one is not None:
        assert not one["converged"] and one["reason"].startswith("max-iter reached"), one["reason"]


# --- one real fit, the cheapest the options allow ----------------------------

def test_fit_stopped_by_max_iter_says_not_converged(tmp_path, capsys):
    """``--max-iter 1`` on the coarsest cheap model (1-D, 0.25 mm, the time
    shift only, no landscape, no reference; ~30 s): fit.json says ``converged: false`` with
    the reason, the last line of the command says NOT converged."""
    out = tmp_path / "fit"
    with jax.numpy_dtype_promotion("standard"):
        rc = fit_spall.main(["--trace", DATA, "--out", str(out), "--spacing", "0.25", "--params", "t_shift",
                             "--max-iter", "1", "--landscape", "0", "--reference", "none"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    s = json.loads((out / "fit.json").read_text())
    assert s["converged"] is False
    assert s["reason"].startswith("max-iter reached: 1 iteration"), s["reason"]
    assert s["iterations"] == 1 and s["max_iter"] == 1 and s["at_bounds"] == {}
    assert np.isfinite(s["fitted"]["t_shift"]["stderr"])
    last = cap.out.strip().splitlines()[-1]
    assert last.startswith("NOT converged: max-iter reached"), last
    assert "Traceback" not in cap.err
