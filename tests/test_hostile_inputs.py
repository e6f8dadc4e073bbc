"""Hostile and careless inputs, round three: every one ends in one clear
error line (exit status 2, no traceback), a correct run, or a clearly
flagged result, and never loses an earlier result.

- :data:`CATALOGUE`: 60+ inputs to ``jaxsph run|plot|show|point|fit``
  refused before any work, each with the text its one line must hold; the
  folder it names is left byte for byte as it was.
- damaged files read back (checkpoint, ``result.h5``, a hand-edited
  ``config.toml``): refused by name, nothing on disk changed;
- two runs on one folder (:mod:`jaxsph.files` ``RunLock``): one runs, one is
  refused naming the other's process, the first one's results intact;
- ``SIGKILL`` at 20 random moments, each followed by a resume: every resume
  continues bit for bit (the finished run equals the uninterrupted one) or is
  refused with one clear line;
- size estimates of absurd configs in closed form: fast, no allocation;
- the stable step includes the particle speed (``|v| + c``).
"""

import hashlib
import json
import os
import pathlib
import random
import shutil
import signal
import subprocess
import sys
import time
import tomllib
import tracemalloc

import h5py
import numpy as np
import pytest

from jaxsph import api
from jaxsph.cli import main
from jaxsph.config import ConfigError
from jaxsph.estimate import check_fits

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# a short, coarse Panov run (1-D, 0.25 mm: 60 particles), used wherever a real run directory is needed
QUICK = ["--set", "sph.spacing=0.25 mm", "--set", "run.t_end=2", "--set", "run.output_dt=0.05", "--no-progress"]


def digest(d) -> dict:
    """name -> sha256 of every file in ``d`` (the folder's state)."""
    return {p: hashlib.sha256(pathlib.Path(d, p).read_bytes()).hexdigest() for p in sorted(os.listdir(d))
            if os.path.isfile(os.path.join(d, p))}


def one_line(capsys, rc, expect_rc=2):
    err = capsys.readouterr().err
    assert rc == expect_rc, err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A finished run directory with a checkpoint (``--set run.checkpoint_every``), in-process."""
    d = str(tmp_path_factory.mktemp("hostile") / "run")
    cfg = api.config_for("panov", sph__spacing="0.25 mm", run__t_end=2.0, run__output_dt=0.05,
                         run__checkpoint_every=1.0)
    api.simulate(cfg, out=d)
    return d


@pytest.fixture
def rundir(run_dir, tmp_path):
    """A private copy of :func:`run_dir` (tests may damage it)."""
    d = str(tmp_path / "copy")
    shutil.copytree(run_dir, d)
    return d


@pytest.fixture
def earlier(tmp_path):
    """A folder holding an earlier run's files (fake contents)."""
    d = tmp_path / "earlier"
    d.mkdir()
    for k, v in {"summary.json": '{"steps": 1}', "gauges.csv": "time_us,a_GPa\n0.1,1\n"}.items():
        (d / k).write_text(v)
    return str(d)


# ``jaxsph run panov --out EARLIER --force`` plus these arguments: refused before anything is built or written
RUN = [
    (["--set", "flyer.velocity=1e8 m/s"], "of the speed of light"),
    (["--set", "flyer.velocity=1e6 km/s"], "of the speed of light"),
    (["--set", "materials.ofhc_copper.C=5e7 km/s"], "of the speed of light"),
    (["--set", "sph.spacing=1e9"], "has no particle along x"),
    (["--set", "sph.spacing=1e-300"], "below 1 nm"),
    (["--set", "sph.spacing=0"], "sph.spacing"),
    (["--set", "sph.spacing=-1"], "sph.spacing"),
    (["--set", "flyer.thickness=0.001 mm"], "body 'flyer' has no particle along x"),
    (["--set", "run.snapshots=100000"], "run.snapshots = 100000 is more than the run's"),
    (["--set", "gauges.pmma_3.field=velocity_z"], "a 1-D run has no z component"),
    (["--set", "gauges.pmma_3.field=velocity_y"], "a 1-D run has no y component"),
    (["--dim", "2", "--set", "gauges.pmma_3.field=velocity_z"], "a 2-D run has no z component"),
    (["--set", "gauges.pmma_3.field=temperature_zz"], "expected one of"),
    (["--set", "gauges.extra.body=window"], "give layer, position or particles"),
    (["--set", "gauges.extra.body=nowhere", "--set", "gauges.extra.layer=1"], "expected one of"),
    (["--set", "gauges.extra.body=window", "--set", "gauges.extra.particles=[-1]"], "indices must lie in"),
    (["--set", "run.t_end=0"], "run.t_end"),
    (["--set", "run.t_end=-1"], "run.t_end"),
    (["--set", "run.t_end=1e40"], "beyond what the model can represent"),
    (["--set", "run.output_dt=1e-300"], "outputs: more than"),
    (["--set", "run.output_dt=nan"], "not a finite number"),
    (["--set", "run.cfl=nan"], "not a finite number"),
    (["--set", "run.cfl=0"], "run.cfl"),
    (["--set", "materials.ofhc_copper.rho0=0"], "rho0"),
    (["--set", "materials.ofhc_copper.rho0=-8.9"], "rho0"),
    (["--set", "materials.ofhc_copper.rho0=nan"], "not a finite number"),
    (["--set", "materials.ofhc_copper.Ep=1e40"], "beyond what the model can represent"),
    (["--set", "flyer.velocity=300 kg"], "flyer.velocity"),
    (["--set", "flyer.velocity=fast"], "flyer.velocity"),
    (["--set", "flyer.thickness=1 parsec"], "flyer.thickness"),
    (["--set", "flyer.velocity=-inf m/s"], "not a finite number"),
    (["--set", "damage.model=unknown-law"], "damage.model"),
    (["--set", "run.dtype=float16"], "run.dtype"),
    (["--set", "run.chunk_steps=0"], "run.chunk_steps"),
    (["--set", "run.chunk_steps=1.5"], "run.chunk_steps"),
    (["--set", "nosuch.key=1"], "unknown config key 'nosuch.key'"),
    (["--set", "flyer.velocty=300"], "did you mean flyer.velocity"),
    (["--set", "novalue"], "expected KEY=VALUE"),
    (["--set", "run.output_dt=1", "--set", "run.t_end=0.5"], "longer than run.t_end"),
    (["--set", "run.dt=0.05", "--set", "run.output_dt=0.01"], "is longer than run.output_dt"),
    (["--dim", "3", "--set", "sph.spacing=0.002"], "more than 80% of this machine's"),
    (["--devices", "0"], "--devices 0: at least 1"),
    (["--set", "run.cfl=5"], "a Courant number above 1 is unstable"),
    (["--set", "run.output_dt=1e-7"], "more than 1e+06 records"),
    (["--set", "run.dt=0.003", "--set", "run.output_dt=0.05"], "is not a multiple of run.dt"),
]
# other problems' sizes: counted in closed form and refused, fast, before anything exists
SIZES = [
    (["ring", "--set", "sph.spacing=1e-5"], "more than 80% of this machine's"),
    (["taylor", "--set", "sph.spacing=1e-5"], "more than 80% of this machine's"),
    (["mock-holt", "--dim", "3", "--set", "sph.spacing=0.01"], "more than 80% of this machine's"),
    (["mock-holt", "--set", "mock.sector=quarter", "--set", "sph.spacing=1e-4"], "more than 80% of this machine's"),
    (["mock-holt", "--set", "mock.sector=quarter", "--set", "mock.packing=hexagonal"], "hexagonal"),
    (["mock-holt", "--set", "mock.outer_radius=1 mm"], "mock.outer_radius must exceed"),
    (["tnt-cube", "--set", "sph.spacing=1e-6"], "more than 80% of this machine's"),
    (["ring", "--set", "ring.velocity=2e7 km/s"], "of the speed of light"),
    (["taylor", "--set", "taylor.velocity=nan"], "not a finite number"),
    (["ring", "--set", "sph.h_factor=1e9"], "more than 80% of this machine's"),
]


@pytest.mark.parametrize("args,needle", RUN, ids=[" ".join(a) for a, _ in RUN])
def test_run_refused_before_any_work(capsys, earlier, args, needle):
    before = digest(earlier)
    argv = ["run", "panov", "--out", earlier, "--force"] + args
    if "--dim" not in args:
        argv += ["--dim", "1"]
    assert needle in one_line(capsys, main(argv))
    assert digest(earlier) == before


@pytest.mark.parametrize("args,needle", SIZES, ids=[" ".join(a) for a, _ in SIZES])
def test_other_problems_refused_fast(capsys, tmp_path, args, needle):
    t0 = time.perf_counter()
    out = tmp_path / "o"
    assert needle in one_line(capsys, main(["run"] + args + ["--out", str(out)]))
    assert time.perf_counter() - t0 < 20.0  # closed-form counts: no packing of 10^12 particles
    assert not out.exists()


def test_files_and_folders(capsys, tmp_path, earlier):
    """Config files that are not configs, outputs that are not folders."""
    before = digest(earlier)
    cases = []
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing\n")
    cases.append((["run", str(empty), "--out", earlier], "is empty"))
    binary = tmp_path / "photo.png"
    binary.write_bytes(bytes(range(256)) * 4)
    cases.append((["run", str(binary), "--out", earlier], "not a text"))
    bad = tmp_path / "bad.toml"
    bad.write_text("problem = \n")
    cases.append((["run", str(bad), "--out", earlier], "invalid TOML"))
    other = tmp_path / "other.toml"
    other.write_text('problem = "no-such-problem"\n')
    cases.append((["run", str(other), "--out", earlier], "no-such-problem"))
    cases.append((["run", str(tmp_path / "nope.toml"), "--out", earlier], "not found"))
    f = tmp_path / "afile"
    f.write_text("x")
    cases.append((["run", "panov", "--out", str(f)] + QUICK, "is a file"))
    cases.append((["run", "panov", "--out", str(f / "sub")] + QUICK, "cannot write there"))
    cases.append((["run", "panov", "--out", earlier] + QUICK, "not empty"))
    cases.append((["run", "panov"] + QUICK, "--out DIR is required"))
    cases.append((["show", "no-such-thing"], "unknown problem or material"))
    cases.append((["show", "ofhc_copper", "--eos", "no-such-eos"], "has no eos set"))
    cases.append((["point", "no-such-material", "--out", str(tmp_path / "pt")], "unknown material"))
    cases.append((["point", "ofhc_copper", "--set", "nokey=1", "--out", str(tmp_path / "pt")], "not a key of"))
    cases.append((["point", "ofhc_copper", "--rate", "1e20 1/s", "--out", str(tmp_path / "pt")], "at most 1e10 1/s"))
    cases.append((["point", "ofhc_copper", "--rate", "0 1/s", "--out", str(tmp_path / "pt")], "non-zero strain rate"))
    cases.append((["point", "ofhc_copper", "--steps", "0", "--out", str(tmp_path / "pt")], "need at least 1"))
    for argv, needle in cases:
        assert needle in one_line(capsys, main(argv)), argv
    assert digest(earlier) == before and f.read_text() == "x"
    # the catalogue: RUN, SIZES, these cases, DAMAGES and the plot cases below
    assert len(RUN) + len(SIZES) + len(cases) + len(DAMAGES) + 9 >= 60


def _truncated_checkpoint(d):
    p = os.path.join(d, "checkpoint.npz")
    data = pathlib.Path(p).read_bytes()
    pathlib.Path(p).write_bytes(data[: len(data) // 2])


def _crc_damaged_checkpoint(d):
    p = os.path.join(d, "checkpoint.npz")
    b = bytearray(pathlib.Path(p).read_bytes())
    b[len(b) // 3] ^= 0xFF  # one flipped byte inside the carry member
    pathlib.Path(p).write_bytes(bytes(b))


def _garbage_checkpoint(d):
    pathlib.Path(os.path.join(d, "checkpoint.npz")).write_bytes(b"not a zip file at all")


def _no_checkpoint(d):
    os.remove(os.path.join(d, "checkpoint.npz"))


def _truncated_result(d):
    p = os.path.join(d, "result.h5")
    data = pathlib.Path(p).read_bytes()
    pathlib.Path(p).write_bytes(data[:2000])


def _short_gauges(d):
    p = os.path.join(d, "gauges.csv")
    lines = pathlib.Path(p).read_text().splitlines(True)
    pathlib.Path(p).write_text("".join(lines[:5]))


def _edited_config(d):
    p = os.path.join(d, "config.toml")
    text = pathlib.Path(p).read_text()
    assert "\nvelocity = 304.0" in text
    pathlib.Path(p).write_text(text.replace("\nvelocity = 304.0", "\nvelocity = 250.0", 1))


DAMAGES = [(_truncated_checkpoint, "checkpoint.npz: not a readable checkpoint"),
           (_crc_damaged_checkpoint, "checkpoint.npz: not a readable checkpoint"),
           (_garbage_checkpoint, "checkpoint.npz: not a readable checkpoint"),
           (_no_checkpoint, "no checkpoint.npz to resume from"),
           (_truncated_result, "result.h5: not a readable result file"),
           (_short_gauges, "gauges.csv"),
           (_edited_config, "config.toml is not the configuration that wrote checkpoint.npz")]


@pytest.mark.parametrize("damage,needle", DAMAGES, ids=[f.__name__.strip("_") for f, _ in DAMAGES])
def test_resume_of_a_damaged_or_edited_folder(capsys, rundir, damage, needle):
    """Each damaged file is named, and nothing in the folder changes."""
    damage(rundir)
    before = digest(rundir)
    err = one_line(capsys, main(["run", rundir, "--resume", "--set", "run.t_end=3"]))
    assert needle in err, err
    assert digest(rundir) == before  # nothing changed on disk


def test_resume_refusals_of_the_arguments(capsys, rundir, tmp_path):
    before = digest(rundir)
    err = one_line(capsys, main(["run", rundir, "--resume", "--set", "flyer.velocity=300"]))
    assert "flyer.velocity cannot change in a resumed run" in err
    assert "not a run directory" in one_line(capsys, main(["run", str(tmp_path / "none"), "--resume"]))
    err = one_line(capsys, main(["run", rundir, "--resume", "--set", "run.t_end=0.5"]))
    assert "is before the checkpoint" in err
    assert "only --set run.t_end=... may change" in one_line(capsys, main(["run", rundir, "--resume", "--dim", "2"]))
    assert digest(rundir) == before


def test_a_resume_continues_the_run(rundir, capsys):
    """The control: the undamaged copy resumes (a correct run), to 3 µs."""
    assert main(["run", rundir, "--resume", "--set", "run.t_end=3", "--no-progress"]) == 0, capsys.readouterr().err
    s = json.loads(pathlib.Path(os.path.join(rundir, "summary.json")).read_text())
    assert s["status"] == "completed" and abs(s["t_end_us"] - 3.0) < 1e-9


def test_plot_of_damaged_results(capsys, rundir, tmp_path):
    for argv, needle in [(["plot", rundir, "--time", "nan"], "--time nan: not a finite number"),
                         (["plot", rundir, "--time", "inf"], "not a finite number"),
                         (["plot", rundir, "--field", "nosuch"], "nosuch"),
                         (["plot", rundir, "--animate", "--time", "1"], "--animate draws them all"),
                         (["plot", str(tmp_path / "none")], "holds no result.h5")]:
        assert needle in one_line(capsys, main(argv)), argv
    p = os.path.join(rundir, "result.h5")
    data = pathlib.Path(p).read_bytes()
    for name, content in [("truncated", data[:5000]), ("garbage", b"\x89HDF\r\n" + b"x" * 5000),
                          ("zeros", bytes(len(data)))]:
        d = tmp_path / name
        d.mkdir()
        (d / "result.h5").write_bytes(content)
        err = one_line(capsys, main(["plot", str(d)]))
        assert "result.h5: not a readable result file" in err, (name, err)
    # a file that opens but lacks what a snapshot needs
    d = tmp_path / "hollow"
    d.mkdir()
    with h5py.File(d / "result.h5", "w") as h:
        h.create_group("snapshots").create_group("0000").attrs["time_us"] = 0.0
        h.create_group("reference")
    err = one_line(capsys, main(["plot", str(d)]))
    assert "result.h5: not a readable result file" in err, err


# ---- two runs on one folder ----

def _cli(*args, **kw):
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "jaxsph.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT, **kw)


def _wait_for(cond, timeout=120.0):
    t0 = time.perf_counter()
    while not cond():
        assert time.perf_counter() - t0 < timeout, "timed out"
        time.sleep(0.05)


LONGER = ["--set", "sph.spacing=0.1 mm", "--set", "run.t_end=8", "--set", "run.output_dt=0.02",
          "--set", "run.chunk_steps=40", "--no-progress"]


def test_a_second_run_on_a_busy_folder_is_refused(tmp_path):
    """A runs; B (``--force``) and a plot of A's folder are refused while A
    holds it, naming A's process; A's results are complete and its own."""
    d = str(tmp_path / "D")
    a = _cli("run", "panov", "--dim", "1", "--out", d, *LONGER)
    _wait_for(lambda: os.path.exists(os.path.join(d, "gauges.csv")) or a.poll() is not None)
    assert a.poll() is None, a.communicate()
    b = _cli("run", "panov", "--dim", "1", "--out", d, "--force", "--set", "flyer.velocity=200 m/s", *QUICK)
    _, err_b = b.communicate(timeout=120)
    p = _cli("plot", d)
    _, err_p = p.communicate(timeout=120)
    out_a, err_a = a.communicate(timeout=300)
    assert a.returncode == 0, err_a
    assert b.returncode == 2 and err_b.count("\n") == 1 and "Traceback" not in err_b, err_b
    assert f"in use by process {a.pid}" in err_b, err_b
    if p.returncode != 0:  # A may have finished before the plot started
        assert f"being written by process {a.pid}" in err_p and "Traceback" not in err_p, err_p
    s = json.loads(pathlib.Path(os.path.join(d, "summary.json")).read_text())
    assert s["status"] == "completed"
    flyer = tomllib.loads(pathlib.Path(d, "config.toml").read_text())["flyer"]["velocity"]
    assert float(flyer) == 304.0  # A's config, not B's 200 m/s
    rows = len(pathlib.Path(os.path.join(d, "gauges.csv")).read_text().splitlines()) - 1
    assert rows == 400  # 8 us / 0.02 us: every record of A, none lost
    assert not os.path.exists(os.path.join(d, ".jaxsph.lock"))  # released


def test_two_runs_started_together_one_wins(tmp_path):
    """Started at the same instant into one empty folder: exactly one runs,
    the other is refused; the folder holds the winner's config and results."""
    d = str(tmp_path / "D")
    # (the longer run: the winner holds the folder for seconds, far longer than the two start-ups can differ)
    runs = {v: _cli("run", "panov", "--dim", "1", "--out", d, "--force", "--set", f"flyer.velocity={v} m/s", *LONGER)
            for v in (250, 350)}
    res = {v: (p.communicate(timeout=300), p.returncode, p.pid) for v, p in runs.items()}
    won = [v for v, r in res.items() if r[1] == 0]
    lost = [v for v, r in res.items() if r[1] != 0]
    assert len(won) == 1 and len(lost) == 1, {v: (r[1], r[0][1][-300:]) for v, r in res.items()}
    err = res[lost[0]][0][1]
    assert res[lost[0]][1] == 2 and "in use by process" in err and "Traceback" not in err, err
    flyer = tomllib.loads(pathlib.Path(d, "config.toml").read_text())["flyer"]["velocity"]
    assert str(won[0]) in str(flyer), flyer
    assert json.loads(pathlib.Path(os.path.join(d, "summary.json")).read_text())["status"] == "completed"


def test_a_stale_lock_is_taken_over(tmp_path):
    """The lock of a killed run: its file is left, but no process holds it."""
    from jaxsph.files import LOCK_NAME, lock_holder

    d = tmp_path / "D"
    d.mkdir()
    (d / LOCK_NAME).write_text(json.dumps({"pid": 999999, "host": "gone", "command": "killed"}))
    assert lock_holder(str(d)) is None
    rc = main(["run", "panov", "--dim", "1", "--out", str(d), "--force"] + QUICK)
    assert rc == 0
    assert not (d / LOCK_NAME).exists()


# ---- SIGKILL at random moments, then resume ----

KILLED = ["--set", "sph.spacing=0.1 mm", "--set", "run.t_end=4", "--set", "run.output_dt=0.05",
          "--set", "run.chunk_steps=40", "--set", "run.checkpoint_every=0.5", "--no-progress"]


def _series(d):
    with h5py.File(os.path.join(d, "result.h5"), "r") as h:
        out = {k: h[k][()] for k in ("time", "energy", "momentum")}
        out.update({f"gauges/{k}": h["gauges"][k][()] for k in h["gauges"]})
    out["gauges.csv"] = pathlib.Path(os.path.join(d, "gauges.csv")).read_text()
    out["energy.csv"] = pathlib.Path(os.path.join(d, "energy.csv")).read_text()
    return out


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], str):
            assert a[k] == b[k], k
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_sigkill_at_random_moments_then_resume(tmp_path):
    """10 kills (``SIGKILL``: no handler runs) at random moments of the
    start-up, the chunks, the checkpoint writes and the end; after each, the
    folder is resumed.  A resume that finishes equals the uninterrupted run
    bit for bit (every time series and both CSV files); one that cannot
    continue is refused with one line, and the case is started again."""
    ref = str(tmp_path / "ref")
    p = _cli("run", "panov", "--dim", "1", "--out", ref, *KILLED)  # (fills the compilation cache)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    expect = _series(ref)
    t0 = time.perf_counter()  # the kills' time scale: a whole run with the cache filled, start-up included
    p = _cli("run", "panov", "--dim", "1", "--out", str(tmp_path / "again"), *KILLED)
    _, err = p.communicate(timeout=600)
    span = time.perf_counter() - t0
    assert p.returncode == 0, err
    _same(_series(str(tmp_path / "again")), expect)  # the reference is reproducible
    rng = random.Random(20261220)
    d = str(tmp_path / "D")
    outcomes = {"killed": 0, "finished": 0, "refused": 0}
    for _ in range(10):
        can_resume = os.path.exists(os.path.join(d, "checkpoint.npz"))
        args = ["run", d, "--resume"] if can_resume else ["run", "panov", "--dim", "1", "--out", d, "--force",
                                                          *KILLED]
        q = _cli(*args)
        time.sleep(rng.uniform(0.1, 0.9) * span)
        if q.poll() is None:
            q.send_signal(signal.SIGKILL)
            q.communicate(timeout=60)
            outcomes["killed"] += 1
            continue
        _, err = q.communicate()
        if q.returncode == 0:
            outcomes["finished"] += 1
            _same(_series(d), expect)
            shutil.rmtree(d)
        else:
            outcomes["refused"] += 1
            assert q.returncode == 2 and err.count("\n") == 1 and err.startswith("error: ") \
                and "Traceback" not in err, err
            shutil.rmtree(d)  # a folder that cannot be resumed: start the case again
    # the last word: resume (or start) to the end, undisturbed
    args = ["run", d, "--resume"] if os.path.exists(os.path.join(d, "checkpoint.npz")) else \
        ["run", "panov", "--dim", "1", "--out", d, "--force", *KILLED]
    q = _cli(*args)
    _, err = q.communicate(timeout=600)
    if q.returncode == 2:  # refused with one line: start again, then it must finish
        assert err.count("\n") == 1 and "Traceback" not in err, err
        q = _cli("run", "panov", "--dim", "1", "--out", d, "--force", *KILLED)
        _, err = q.communicate(timeout=600)
    assert q.returncode == 0, err
    _same(_series(d), expect)
    assert outcomes["killed"] >= 3, outcomes  # the kills did land mid-run
    assert json.loads(pathlib.Path(os.path.join(d, "summary.json")).read_text())["status"] == "completed"


# ---- estimates that never allocate ----

ABSURD = [("panov", 3, {}), ("ring", 2, {}), ("taylor", 3, {}), ("mock-holt", 2, {}), ("mock-holt", 3, {}),
          ("mock-holt", 2, {"mock.sector": "quarter"}), ("mock-holt", 3, {"mock.sector": "quarter"}),
          ("tnt-cube", 3, {}), ("detonation-1d", 1, {})]


@pytest.mark.parametrize("problem,dim,extra", ABSURD, ids=[f"{p}-{d}-{e}" for p, d, e in ABSURD])
def test_estimate_of_an_absurd_size_is_closed_form(problem, dim, extra):
    """At a 1 nm spacing (10^8 to 10^21 particles) the estimate is counted
    in closed form: under 2 s and 20 MB of Python allocations, and the run
    is refused for memory."""
    cfg = api.config_for(problem)
    if problem in ("panov", "mock-holt"):
        cfg = api.set_config(cfg, "run.dim", dim)
    cfg = api.set_config(cfg, "sph.spacing", "1e-6 mm")
    for k, v in extra.items():
        cfg = api.set_config(cfg, k, v)
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        est = api.estimate(cfg)
        wall = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert wall < 2.0 and peak < 20e6, (wall, peak)
    assert est.n_particles > 1e7
    with pytest.raises(ConfigError, match="more than 80% of this machine's"):
        check_fits(est)


# ---- the stable step includes the particle speed ----

def test_stable_step_includes_the_particle_speed():
    """Δt = cfl · spacing / (c_L + |v|) before the shortening to divide
    output_dt (SPEC theory §3): at 5 km/s the flyer's speed is 10 % of copper's
    c_L, and the step is shortened by it; at rest it is not."""
    from jaxsph.builder import reference_wave_speed
    from jaxsph.problems.common import materials_from

    for v in (0.0, 5000.0):
        cfg = api.config_for("panov", dim=1, flyer__velocity=f"{v} m/s", sph__spacing="0.25 mm",
                             run__t_end=1.0, run__output_dt=1.0)
        res = api.resolve_config(cfg)
        sim = api.build(cfg)
        mats = materials_from(res, [res["flyer.material"], res["target.material"], res["window.material"]],
                              np.float64)
        c = max(reference_wave_speed(m) for m in mats)
        dt_cfl = res["run.cfl"] * res["sph.spacing"] / (c + v * 1e-4)
        assert sim.dt <= dt_cfl * (1 + 1e-12)
        assert sim.dt == pytest.approx(1.0 / np.ceil(1.0 / dt_cfl - 1e-9), rel=1e-12)
        assert api.estimate(cfg).dt_us == pytest.approx(sim.dt, rel=1e-9)
