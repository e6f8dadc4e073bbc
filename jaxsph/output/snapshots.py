"""Particle snapshots of a run directory: read them from ``result.h5`` and draw them.

``jaxsph plot DIR [--field F] [--time T]`` (:func:`plot_snapshot`): one
snapshot, the particles coloured by a field; in 1-D the field against the
current position (one colour per body), in 2-D the particles at their
current positions, in 3-D a 3-D scatter.  ``--animate`` (:func:`animate`):
every snapshot as one frame of an animated GIF, written with matplotlib's
``PillowWriter`` (Pillow is a dependency of matplotlib, so it is always
there), with one colour scale for all frames.

Fields: every per-particle dataset of a snapshot group (``damage``,
``damage_mean``, ``pressure``, ``stress_xx``, ``density``, ``eps_p``,
``fragment``, ``temperature`` where carried), ``body`` and ``mass`` from
``reference/``, and ``velocity`` (magnitude) or ``velocity_x|y|z``.
"""

from __future__ import annotations

import contextlib
import os

import h5py
import numpy as np

from ..config import ConfigError
from ..files import lock_holder, save_figure

__all__ = ["load_snapshot", "snapshot_fields", "plot_snapshot", "animate"]

# labels of the fields (unit from the dataset's ``units`` attribute)
_LABELS = {"damage": "damage (fraction of bonds broken)", "damage_mean": "damage (mean of the bonds' D)",
           "pressure": "pressure", "stress_xx": "σ_xx (compression +)", "density": "density",
           "eps_p": "equivalent plastic strain", "fragment": "fragment id", "body": "body",
           "velocity": "|velocity|", "temperature": "temperature", "mass": "particle mass"}
_CATEGORICAL = ("fragment", "body")


def _open(run_dir):
    path = os.path.join(run_dir, "result.h5")
    if not os.path.exists(path):
        raise ConfigError(f"{run_dir!r} holds no result.h5 (a run directory of `jaxsph run`?)")
    holder = lock_holder(run_dir)
    if holder is not None:
        raise ConfigError(f"{run_dir!r} is being written by process {holder.get('pid', '?')} "
                          f"({holder.get('command') or 'a jaxsph run'}); plot it once that run has ended")
    try:
        h = h5py.File(path, "r")
    except Exception as e:  # noqa: BLE001 - h5py's errors on a file that is not HDF5 or is truncated
        raise _damaged(path, e) from None
    try:
        ok = "snapshots" in h and len(h["snapshots"]) and "reference" in h
    except Exception as e:  # noqa: BLE001
        h.close()
        raise _damaged(path, e) from None
    if not ok:
        h.close()
        raise ConfigError(f"{path}: no snapshots (run.snapshots = 0?)")
    return h


def _damaged(path, e) -> ConfigError:
    return ConfigError(f"{path}: not a readable result file, damaged or truncated ({type(e).__name__}: {e})")


@contextlib.contextmanager
def _reading(run_dir):
    """``result.h5`` of ``run_dir`` open for reading; a damaged file (a
    missing dataset, a truncated chunk) is one :class:`ConfigError` naming it."""
    h = _open(run_dir)
    try:
        yield h
    except ConfigError:
        raise
    except (KeyError, OSError, ValueError, IndexError, TypeError, RuntimeError) as e:
        raise _damaged(os.path.join(run_dir, "result.h5"), e) from None
    finally:
        h.close()


def snapshot_fields(h) -> list[str]:
    """The field names :func:`load_snapshot` accepts for the file ``h``."""
    grp = h["snapshots"][sorted(h["snapshots"])[0]]
    dim = grp["x"].shape[1]
    names = [k for k in grp if grp[k].ndim == 1]
    names += [k for k in ("body", "mass") if k in h["reference"]]
    return names + ["velocity"] + [f"velocity_{c}" for c in "xyz"[:dim]]


def load_snapshot(h, key: str, field: str):
    """``(time_us, x [N, dim] cm, values [N], unit)`` of snapshot ``key``."""
    grp = h["snapshots"][key]
    if field not in snapshot_fields(h):
        raise ConfigError(f"--field {field!r}: expected one of {', '.join(snapshot_fields(h))}")
    x = grp["x"][()]
    if field.startswith("velocity"):
        v = grp["v"][()]
        vals = np.linalg.norm(v, axis=1) if field == "velocity" else v[:, "xyz".index(field[-1])]
        unit = grp["v"].attrs["units"]
    else:
        ds = grp[field] if field in grp else h["reference"][field]
        vals, unit = ds[()], ds.attrs.get("units", "1")
    return float(grp.attrs["time_us"]), x, np.asarray(vals, float), str(unit)


def _keys_and_times(h):
    keys = sorted(h["snapshots"])
    return keys, np.array([float(h["snapshots"][k].attrs["time_us"]) for k in keys])


def _label(field, unit):
    base = _LABELS.get(field, field.replace("_", " "))
    return base if unit in ("1", "index") else f"{base} ({unit})"


def _limits(field, values):
    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    if field in ("damage", "damage_mean"):
        return 0.0, 1.0
    return (lo, hi) if hi > lo else (lo - 0.5, hi + 0.5)


def _draw(fig, ax, h, key, field, lims, body):
    """Draw snapshot ``key`` onto ``ax``; returns the artist (for a colour bar)."""
    t, x, vals, unit = load_snapshot(h, key, field)
    dim = x.shape[1]
    cmap = "tab20" if field in _CATEGORICAL else "viridis"
    kw = dict(c=vals, cmap=cmap, vmin=lims[0], vmax=lims[1])
    if dim == 1:
        names = str(h["reference"]["body"].attrs.get("names", "")).split(",")
        for k in np.unique(body):
            sel = body == k
            ax.plot(10 * x[sel, 0], vals[sel], ".", ms=2.5, label=names[k] if k < len(names) else f"body {k}")
        ax.set_xlabel("position x (mm)")
        ax.set_ylabel(_label(field, unit))
        ax.set_ylim(lims[0] - 0.05 * (lims[1] - lims[0]), lims[1] + 0.05 * (lims[1] - lims[0]))
        ax.legend(fontsize=7, loc="upper right", markerscale=3)
        art = None
    elif dim == 2:
        art = ax.scatter(10 * x[:, 0], 10 * x[:, 1], s=max(0.2, 4000.0 / len(x)), lw=0, **kw)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    else:
        art = ax.scatter(10 * x[:, 0], 10 * x[:, 1], 10 * x[:, 2], s=max(0.2, 4000.0 / len(x)), lw=0, **kw)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
    ax.set_title(f"{_label(field, unit)} at t = {t:.2f} µs", fontsize=9)
    return art, unit


def _figure(plt, dim):
    fig = plt.figure(figsize=(7.0, 4.0 if dim == 1 else 5.6))
    ax = fig.add_subplot(projection="3d" if dim == 3 else None)
    return fig, ax


def plot_snapshot(run_dir, field: str = "damage", time: float | None = None, out: str | None = None) -> str:
    """Draw the snapshot nearest ``time`` (µs; default the last) of
    ``run_dir/result.h5`` coloured by ``field``; returns the PNG's path
    (default ``run_dir/snapshot_<field>_<NNNN>.png``)."""
    from .plots import _pyplot

    plt = _pyplot()
    with _reading(run_dir) as h:
        keys, times = _keys_and_times(h)
        k = len(keys) - 1 if time is None else int(np.argmin(np.abs(times - time)))
        _, x, vals, _ = load_snapshot(h, keys[k], field)
        body = h["reference"]["body"][()]
        fig, ax = _figure(plt, x.shape[1])
        art, unit = _draw(fig, ax, h, keys[k], field, _limits(field, vals), body)
        if art is not None:
            fig.colorbar(art, ax=ax, label=_label(field, unit), shrink=0.8)
        fig.tight_layout()
        out = out or os.path.join(run_dir, f"snapshot_{field}_{keys[k]}.png")
        save_figure(fig, out, dpi=120)
        plt.close(fig)
    return out


def animate(run_dir, field: str = "damage", out: str | None = None, fps: int = 4) -> str:
    """Every snapshot of ``run_dir/result.h5`` as a frame of an animated GIF
    (``PillowWriter``), one colour scale for all; returns its path (default
    ``run_dir/snapshots_<field>.gif``)."""
    from matplotlib.animation import PillowWriter

    from .plots import _pyplot

    plt = _pyplot()
    out = out or os.path.join(run_dir, f"snapshots_{field}.gif")
    with _reading(run_dir) as h:
        keys, _ = _keys_and_times(h)
        allv = np.concatenate([load_snapshot(h, k, field)[2] for k in keys])
        lims = _limits(field, allv)
        body = h["reference"]["body"][()]
        dim = h["snapshots"][keys[0]]["x"].shape[1]
        fig, ax = _figure(plt, dim)
        # fixed axes: the union of every frame's positions
        xs = np.concatenate([h["snapshots"][k]["x"][()] for k in keys]) * 10
        writer = PillowWriter(fps=fps)
        with writer.saving(fig, out, dpi=90):
            bar = None
            for k in keys:
                ax.clear()
                art, unit = _draw(fig, ax, h, k, field, lims, body)
                if dim >= 2:
                    ax.set_xlim(xs[:, 0].min(), xs[:, 0].max())
                    ax.set_ylim(xs[:, 1].min(), xs[:, 1].max())
                else:
                    ax.set_xlim(xs[:, 0].min(), xs[:, 0].max())
                if art is not None and bar is None:
                    bar = fig.colorbar(art, ax=ax, label=_label(field, unit), shrink=0.8)
                writer.grab_frame()
        plt.close(fig)
    return out
