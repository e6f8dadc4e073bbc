"""mkdocs hooks.

- The README is the site's home page (one copy of the text, in the
  repository root); ``docs/index.md`` is only its placeholder.
- Measured tables whose numbers a benchmark script wrote as JSON are not
  copied by hand: a page holds a placeholder

      <!-- table: benchmarks/scaling.json -->

  (a path relative to the repository root: a ``.json`` file, a ``.jsonl``
  file, or a folder of ``*_bench.json`` files) and the table is rendered from
  that file at build time, so the page shows what the script wrote.

The notebooks are ``docs/notebooks``, a link to ``notebooks/``.
"""

import json
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
PLACEHOLDER = re.compile(r"<!--\s*table:\s*(\S+)\s*-->")


def on_page_read_source(page, config):
    if page.file.src_uri == "index.md":
        # the README's links into docs/ are relative to the repository root
        return (ROOT / "README.md").read_text().replace("](docs/", "](")
    return None


def on_page_markdown(markdown, page, config, files):
    return PLACEHOLDER.sub(lambda m: render_table(m.group(1)), markdown)


# --- rendering -----------------------------------------------------------------

def _g(x, digits=3):
    """A number as the tables write it: 3 significant digits, e-notation when
    it is large or small."""
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    if x == 0:
        return "0"
    a = abs(x)
    if a >= 1e5 or a < 1e-3:
        return f"{x:.{digits - 1}e}".replace("e+0", "e").replace("e-0", "e-").replace("e+", "e")
    if a >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _table(header, rows, align=None):
    align = align or ["---:"] * len(header)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _scaling(data):
    """``benchmarks/scaling.py`` output: one series per dtype/damage."""
    rows = data["rows"]
    series = []
    for r in rows:
        key = (r["dtype"], r["damage"])
        if key not in series:
            series.append(key)
    if len(series) == 1:
        out = [[f"{r['N']:,}", r["steps"], _g(r["s_per_step"]), _g(r["particle_steps_per_s"]),
                _g(r["build_s"]), _g(r["peak_rss_MB"] / 1e3)] for r in rows]
        head = ["N", "steps timed", "s/step", "particle-steps/s", "set-up s", "peak RSS GB"]
        table = _table(head, out)
    else:
        sizes = sorted({r["N"] for r in rows})
        by = {(r["N"], r["dtype"], r["damage"]): r for r in rows}
        name = lambda s: s[0] + ("" if s[1] == "none" else " + damage")
        out = []
        for n in sizes:
            cells = []
            for s in series:
                r = by.get((n, *s))
                cells.append(_g(1e3 * r["s_per_step"]) if r and not r.get("errors") else "–")
            out.append([f"{n:,}"] + cells)
        table = _table(["N (ms/step)"] + [name(s) for s in series], out)
    slopes = data.get("slopes", {})
    if slopes:
        table += "\n\nLog-log slope of time per step against N: " + ", ".join(
            f"{k.split('/')[0] + ('' if k.endswith('/none') else ' + damage')} {v:.2f}" for k, v in slopes.items()) + "."
    return table


def _peer(data):
    """``benchmarks/peer_lammps.py`` output: LAMMPS and jaxsph on one block."""
    ref = next((r for r in data if r["code"].startswith("LAMMPS") and r.get("ranks") == 2), None)
    out = []
    for r in data:
        ratio = ref["s_per_step"] / r["s_per_step"] if ref else None
        kb = r["peak_rss_MB"] * 1e3 / r["N"]
        out.append([r["code"], r["config"], _g(r["s_per_step"]), _g(r["particle_steps_per_s"]),
                    _g(r["bond_updates_per_s"]), _g(ratio), _g(kb)])
    head = ["code", "configuration", "s/step", "particle-steps/s", "bond-updates/s",
            "ratio to LAMMPS 2 ranks", "peak RSS kB/particle"]
    n = data[0]["N"]
    return (_table(head, out, ["---", "---"] + ["---:"] * 5)
            + f"\n\nBlock of {n:,} particles, {data[0]['bonds']:,} bonds (both codes find the same bonds).")


def _mock_holt_3d(folder):
    """``benchmarks/mock_holt_3d.py`` output: one ``*_bench.json`` per run."""
    out = []
    for f in sorted(folder.glob("*_bench.json"), key=lambda p: -json.loads(p.read_text())["spacing_mm"]):
        d = json.loads(f.read_text())
        s = d["summary"]
        out.append([f"{s['spacing_mm']:g} mm", f"{s['n_case']} + {s['n_products']}",
                    "Cochran–Banner" if s["damage"] else "none", s["steps"], f"{s['wall_s']:.0f}",
                    _g(s["particle_steps_per_s"], 2), f"{d['rss_peak_gb']:.2f} GB",
                    f"{s['wall_velocity_m_s']:.0f}", f"{100 * s['energy_error_max']:.2f} %",
                    _g(s["momentum_max_rel"], 2), f"{100 * s['products_leaked_fraction']:.2f} %",
                    "none" if s["fracture_time_us"] is None else f"{s['fracture_time_us']:g} µs",
                    s["n_fragments"]])
    head = ["spacing", "particles (case + products)", "damage", "steps", "wall (s)", "particle-steps/s",
            "peak RSS", "wall velocity at 60 µs (m/s)", "energy error (max)", "momentum (max, rel.)",
            "leaked", "through-wall crack", "fragments"]
    return _table(head, out, ["---"] * 3 + ["---:"] * 10)


def _memory_caps(lines):
    """``benchmarks/mock_holt_3d_memory.py`` output: XLA's memory analysis."""
    rows = [l for l in lines if "spacing_mm" in l]
    fit = next((l for l in lines if "bytes_per_particle" in l), None)
    out = [[f"{r['spacing_mm']:g} mm", f"{r['n']:,}", f"{r['n_case']:,} + {r['n_products']:,}",
            f"{r['total'] / 1e6:.0f}", f"{r['per_particle'] / 1e3:.1f}"] for r in rows]
    table = _table(["spacing", "particles", "case + products", "chunk MB", "kB per particle"], out)
    if fit:
        table += (f"\n\nFit: {fit['fixed_bytes'] / 1e6:.0f} MB + "
                  f"{fit['bytes_per_particle'] / 1e3:.1f} kB per particle.")
    return table


def render_table(rel):
    path = ROOT / rel
    if path.is_dir():
        return _mock_holt_3d(path) + f"\n\n*(rendered from `{rel}`)*"
    if path.suffix == ".jsonl":
        lines = [json.loads(l) for l in path.read_text().splitlines() if l.strip()]
        return _memory_caps(lines) + f"\n\n*(rendered from `{rel}`)*"
    data = json.loads(path.read_text())
    if isinstance(data, list):
        body = _peer(data)
    elif "rows" in data:
        body = _scaling(data)
    else:
        raise ValueError(f"docs/hooks.py: no table renderer for {rel}")
    return body + f"\n\n*(rendered from `{rel}`)*"
