"""The catalogue of bad input (issue #15 items 1, 2 and 9): every refusal is
exit status 2 (or 130 for an interrupt), exactly one line on stderr, no
traceback, and an earlier run's files are left as they were."""

import json
import math
import os

import numpy as np
import pytest

from jaxsph import api
from jaxsph.cli import main
from jaxsph.config import ConfigError

SHORT = ["--set", "run.t_end=0.4", "--set", "run.output_dt=0.02", "--no-progress"]


@pytest.fixture
def earlier(tmp_path):
    """A directory holding an earlier run's files (fake contents) and their bytes."""
    d = tmp_path / "earlier"
    d.mkdir()
    files = {"summary.json": '{"steps": 1}', "gauges.csv": "time_us,a_GPa\n0.1,1\n", "damage.png": "png"}
    for k, v in files.items():
        (d / k).write_text(v)
    return d, files


def untouched(d, files):
    return {p.name: p.read_text() for p in d.iterdir()} == files


def one_line_error(capsys, rc, expect_rc=2):
    err = capsys.readouterr().err
    assert rc == expect_rc, err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    return err


# input -> message: each refused before anything is built or written
CATALOGUE = [
    (["--set", "run.output_dt=nan"], "run.output_dt = nan: not a finite number"),
    (["--set", "flyer.velocity=nan m/s"], "flyer.velocity = 'nan m/s': not a finite number"),
    (["--set", "materials.ofhc_copper.rho0=nan"], "rho0 = nan: not a finite number"),
    (["--set", "run.t_end=inf"], "run.t_end = inf: not a finite number"),
    (["--set", "flyer.velocity=-inf m/s"], "not a finite number"),
    (["--set", "run.output_dt=1", "--set", "run.t_end=0.5"], "run.output_dt = 1 us is longer than run.t_end"),
    (["--set", "run.dt=0.05"], "run.dt = 0.05 us is longer than run.output_dt"),
    (["--dim", "3", "--set", "sph.spacing=0.002"], "more than 80% of this machine's"),
    (["--set", "flyer.velocty=300"], "did you mean flyer.velocity"),
]


@pytest.mark.parametrize("args,needle", CATALOGUE)
def test_refused_before_any_work(tmp_path, capsys, earlier, args, needle):
    d, files = earlier
    rc = main(["run", "panov", "--out", str(d), "--force"] + SHORT[:4] + args + ["--no-progress"])
    err = one_line_error(capsys, rc)
    assert needle in err
    assert untouched(d, files)  # --force clears only once the new run is built


@pytest.mark.parametrize("args,needle", [
    (["--set", "flyer.thickness=0.05 mm"], "body 'flyer' is one particle thick along x"),
    (["--set", "gauges.g.body=target", "--set", "gauges.g.position=15.0"], "outside body 'target'"),
    (["--set", "gauges.g.body=target", "--set", "gauges.g.position=-0.2"], "outside body 'target'"),
])
def test_refused_by_the_builder_keeps_earlier_outputs(capsys, earlier, args, needle):
    d, files = earlier
    rc = main(["run", "panov", "--out", str(d), "--force"] + SHORT + args)
    assert needle in one_line_error(capsys, rc)
    assert untouched(d, files)


def test_config_files(tmp_path, capsys, earlier):
    d, files = earlier
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing\n")
    assert "is empty" in one_line_error(capsys, main(["run", str(empty), "--out", str(d)]))
    binary = tmp_path / "photo.png"
    binary.write_bytes(bytes(range(256)) * 4)
    err = one_line_error(capsys, main(["run", str(binary), "--out", str(d)]))
    assert "photo.png" in err and "not a text" in err
    bad = tmp_path / "bad.toml"
    bad.write_text("problem = \n")
    assert "invalid TOML" in one_line_error(capsys, main(["run", str(bad), "--out", str(d)]))
    assert "not found" in one_line_error(capsys, main(["run", str(tmp_path / "nope.toml"), "--out", str(d)]))
    assert untouched(d, files)


def test_bad_out(tmp_path, capsys, earlier):
    d, files = earlier
    f = tmp_path / "afile"
    f.write_text("x")
    assert "is a file" in one_line_error(capsys, main(["run", "panov", "--out", str(f)] + SHORT))
    err = one_line_error(capsys, main(["run", "panov", "--out", str(f / "sub")] + SHORT))
    assert "cannot write there" in err
    err = one_line_error(capsys, main(["run", "panov", "--out", str(d)] + SHORT))  # no --force
    assert "not empty" in err and "--force" in err
    assert "--out DIR is required" in one_line_error(capsys, main(["run", "panov"] + SHORT))
    assert untouched(d, files) and f.read_text() == "x"


def test_api_messages(tmp_path, earlier):
    d, files = earlier
    cfg = api.config_for("panov", run__t_end=0.4)
    with pytest.raises(ConfigError, match=r"use force=True \(CLI: --force\)"):
        api.simulate(cfg, out=str(d))
    from jaxsph.time.driver import Result

    r = Result(time=np.zeros(1), gauges={"pmma_3": np.zeros(1), "pmma_1": np.zeros(1)}, energy=np.zeros((1, 5)),
               momentum=np.zeros((1, 1)), sim=None, steps=0, wall_s=0.0, jit_s=0.0)
    with pytest.raises(ConfigError, match="unknown gauge 'pmma_2'; this run's gauges: pmma_3, pmma_1"):
        r.gauge_GPa("pmma_2")
    assert untouched(d, files)


def test_dry_run_prints_the_estimate_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "dry"
    rc = main(["run", "panov", "--dim", "2", "--out", str(out), "--dry-run", "--set", "run.t_end=0.71",
               "--set", "run.output_dt=0.02"])
    text = capsys.readouterr()
    assert rc == 0 and not out.exists()
    assert "3240 particles + 3240 ghosts, 20 bond slots" in text.out
    assert "249 steps of 0.002857 us, 36 outputs" in text.out  # Δt shortened to divide output_dt, as built
    assert "not a multiple of run.output_dt = 0.02 us: the run ends at the next output, t = 0.72 us" in text.out


def test_force_removes_what_the_new_run_does_not_rewrite(tmp_path, capsys):
    d = tmp_path / "f"
    d.mkdir()
    (d / "damage.png").write_text("old")
    (d / "fragments.png").write_text("old")
    (d / "notes.txt").write_text("mine")
    rc = main(["run", "panov", "--damage", "none", "--out", str(d), "--force", "--set", "sph.spacing=0.1 mm"] + SHORT)
    assert rc == 0, capsys.readouterr().err
    assert not (d / "damage.png").exists() and not (d / "fragments.png").exists()
    assert (d / "notes.txt").read_text() == "mine"  # not a jaxsph output: kept
    s = json.loads((d / "summary.json").read_text())
    assert s["status"] == "completed"
    log = (d / "run.log").read_text().splitlines()
    assert log[0].startswith("started") and log[1].startswith("# problem panov")
    assert any(line.startswith("step ") and "ETA" in line for line in log)
    assert log[-1].startswith("completed at step")


def test_resume_refusals(tmp_path, capsys, earlier):
    d, files = earlier
    assert "no config.toml there" in one_line_error(capsys, main(["run", str(d), "--resume"]))
    assert "not a run directory" in one_line_error(capsys, main(["run", str(tmp_path / "none"), "--resume"]))
    (d / "config.toml").write_text('problem = "panov"\n[run]\nt_end = 0.4\n')
    files = {**files, "config.toml": (d / "config.toml").read_text()}
    err = one_line_error(capsys, main(["run", str(d), "--resume", "--set", "flyer.velocity=300"]))
    assert "flyer.velocity cannot change in a resumed run" in err
    assert "no checkpoint.npz" in one_line_error(capsys, main(["run", str(d), "--resume"]))
    assert untouched(d, files)


@pytest.fixture
def trace(tmp_path):
    p = tmp_path / "trace.csv"
    t = np.linspace(0, 10, 200)
    p.write_text("time_us,stress_GPa\n" + "".join(f"{a},{0.1 * math.sin(a)}\n" for a in t))
    return p


@pytest.mark.parametrize("args,needle", [
    (["--init", "foo"], "--init 'foo': expected NAME=VALUE"),
    (["--init", "x=abc"], "--init x: unknown parameter"),
    (["--init", "d_crit=abc"], "'abc' is not a number"),
    (["--init", "d_crit=nan"], "not a finite number"),
])
def test_fit_spall_refusals(tmp_path, capsys, trace, args, needle):
    from calibration.fit_spall import main as fit_main

    rc = fit_main(["--trace", str(trace), "--out", str(tmp_path / "fit")] + args)
    assert needle in one_line_error(capsys, rc)
    assert not (tmp_path / "fit").exists()


def test_fit_spall_files(tmp_path, capsys, trace):
    from calibration.fit_spall import main as fit_main

    err = one_line_error(capsys, fit_main(["--trace", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o")]))
    assert "missing.csv" in err and "no such file" in err
    f = tmp_path / "afile"
    f.write_text("x")
    assert "cannot write there" in one_line_error(capsys, fit_main(["--trace", str(trace), "--out", str(f / "o")]))
    old = tmp_path / "old"
    old.mkdir()
    (old / "fit.json").write_text("{}")
    err = one_line_error(capsys, fit_main(["--trace", str(trace), "--out", str(old)]))
    assert "holds an earlier fit (fit.json); use --force" in err
    assert (old / "fit.json").read_text() == "{}"


def test_mock_holt_size_rule_counts_as_built_and_refuses_a_3d_run_too_big(tmp_path, capsys, monkeypatch):
    """``--dry-run`` of mock-holt counts case and product particles with the
    builder's packing (equal to the built simulation's counts, 2-D 4 mm and
    3-D 9.5 mm); a 3-D run at 3 mm (100,045 particles, about 22.8 GB by the
    measured per-particle peak) is refused on a 24 GB machine (the CI's;
    physical memory set to 24 GB here) before anything is written."""
    from jaxsph import api, estimate

    monkeypatch.setattr(estimate, "physical_memory", lambda: 24 * 10**9)

    for dim, sp in ((2, 4.0), (3, 9.5)):
        cfg = api.set_config(api.set_config(api.config_for("mock-holt"), "run.dim", dim), "sph.spacing", sp)
        est = api.estimate(cfg)
        sim = api.build(cfg)
        assert est.n_particles == sim.meta["n_case"] + sim.meta["n_products"], (dim, est.n_particles)
    cfg = api.set_config(api.set_config(api.config_for("mock-holt"), "run.dim", 3), "sph.spacing", 3.0)
    est = api.estimate(cfg)
    assert est.n_particles == 100045
    out = tmp_path / "mh3"
    rc = main(["run", "mock-holt", "--dim", "3", "--set", "sph.spacing=3", "--out", str(out)])
    assert "this run needs about 22.8 GB" in one_line_error(capsys, rc)
    assert not out.exists()


def test_mock_holt_quarter_sector_refuses_hexagonal_packing(tmp_path, capsys):
    """``mock.sector = quarter`` needs a packing symmetric under both mirrors
    with no particle on a plane; the hexagonal lattice has a row on y = 0:
    refused by name before anything is written."""
    out = tmp_path / "mhq"
    rc = main(["run", "mock-holt", "--set", "mock.sector=quarter", "--set", "mock.packing=hexagonal",
               "--out", str(out)])
    msg = one_line_error(capsys, rc)
    assert "mock.sector = quarter" in msg and "hexagonal" in msg, msg
    assert not out.exists()
