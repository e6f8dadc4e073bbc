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
    if len({r["N"] for r in rows}) == 1 and len(rows) > 1:  # one size, several configurations: a row each
        out = [[f"{r['N']:,}", r["dtype"], "on" if r.get("contact", True) else "off", r["steps"], _g(r["s_per_step"]),
                _g(r["particle_steps_per_s"]), _g(r["build_s"]), _g(r["peak_rss_MB"] / 1e3)] for r in rows]
        return _table(["N", "dtype", "contact", "steps timed", "s/step", "particle-steps/s", "set-up s",
                       "peak RSS GB"], out)
    if len(series) == 1:
        both = len({r.get("contact", True) for r in rows}) > 1  # a contact column where the rows differ in it
        out = [[f"{r['N']:,}"] + (["on" if r.get("contact", True) else "off"] if both else [])
               + [r["steps"], _g(r["s_per_step"]), _g(r["particle_steps_per_s"]), _g(r["build_s"]),
                  _g(r["peak_rss_MB"] / 1e3)] for r in rows]
        head = ["N"] + (["contact"] if both else []) + ["steps timed", "s/step", "particle-steps/s", "set-up s",
                                                         "peak RSS GB"]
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


def _fit_resolution(data):
    """``benchmarks/fit_resolution.py`` output: discretisation error against the signatures, and the bias."""
    sp = data["spacings_mm"]
    h, fine = data["fit_spacing_mm"], sp[-1]
    out = []
    for r in data["rms"]:
        out.append([r["window"], _g(r["tau_us"]), " / ".join(_g(x) for x in r["rms_halving_on"]),
                    " / ".join(_g(x) for x in r["rms_halving_off"]), _g(r["rms_fit_to_finest"]),
                    f"{_g(r[f'sig5@{h:g}'])} / {_g(r[f'sig5@{fine:g}'])}",
                    f"{_g(r[f'dc5@{h:g}'])} / {_g(r[f'dc5@{fine:g}'])}", _g(r[f"dt2@{h:g}"])])
    pairs = " / ".join(f"{a:g}→{b:g}" for a, b in zip(sp, sp[1:]))
    head = ["window", "filter τ (µs)", f"RMS halving {pairs} (GPa)", "same, damage off", f"{h:g} vs {fine:g} mm",
            f"Σ +5 % at {h:g} / {fine:g} mm", f"D_crit +5 % at {h:g} / {fine:g} mm", f"Δt/2 at {h:g} mm"]
    t1 = _table(head, out, ["---"] + ["---:"] * 7)
    b = [[f"{x['model_mm']:g} mm", f"{x['data_mm']:g} mm", f"{100 * x['sigma_rel']:+.1f} %",
          f"{100 * x['d_crit_rel']:+.1f} %", f"{x['t_shift_us']:+.4f}", _g(x["rms_data_GPa"]),
          _g(x["rms_after_fit_GPa"])] for x in data["linearised_bias"]]
    t2 = _table(["model", "trace of", "Σ", "D_crit", "t_shift (µs)", "RMS before (GPa)", "RMS after (GPa)"], b)
    return t1 + "\n\nLinearised fit of a noise-free trace of another spacing:\n\n" + t2


def _coverage(data):
    """``benchmarks/calibration_coverage.py`` output: bias and 95 % coverage."""
    s = data["settings"]
    out = []
    for name, summ in [("all", data["all"])] + [(f"truth {i + 1}", t) for i, t in enumerate(data["per_truth"])]:
        for n, v in summ.items():
            unit = "%" if v["bias_unit"] == "relative" else "µs"
            f = 100.0 if unit == "%" else 1.0
            nd = 2 if unit == "%" else 4
            out.append([name, n, f"{f * v['mean_bias']:+.{nd}f} {unit}", f"{f * v['rms_error']:.{nd}f} {unit}",
                        f"{v['coverage_stat']:.2f}", f"{v['coverage_total']:.2f}", v["n"]])
    head = ["set", "parameter", "mean bias", "RMS error", "95 % coverage (statistical)",
            "95 % coverage (with discretisation)", "fits"]
    return (_table(head, out, ["---", "---"] + ["---:"] * 5)
            + f"\n\nTwins at {s['twin_spacing']:g} mm, fitted at {s['fit_spacing']:g} mm corrected to "
              f"{s['reference']} mm, noise {s['noise']:g} GPa, truths {s['truths']}, {s['seeds']} seeds each.")


def _fit_json(data):
    """A ``fit.json`` of ``python -m calibration.fit_spall``: the levels and the fitted values."""
    names = list(data["fitted"])
    out = []
    for lv in data.get("levels", []):
        where = "plain fit" if lv["spacing_mm"] is None else f"corrected to {lv['spacing_mm']:g} mm"
        out.append([where] + [_g(lv["theta"][n], 4) for n in names] + [len(lv["outer"])])
    t1 = _table(["level"] + names + ["outer iterations"], out, ["---"] + ["---:"] * (len(names) + 1))
    f = data["fitted"]
    rows = [[n, _g(f[n]["value"], 4), f[n]["unit"], _g(f[n]["stderr_statistical"], 2),
             _g(f[n]["discretisation"], 2), _g(f[n].get("settling"), 2), _g(f[n]["stderr"], 2)] for n in names]
    t2 = _table(["parameter", "fitted", "unit", "statistical σ", "discretisation", "settling", "total σ"], rows,
                ["---", "---:", "---", "---:", "---:", "---:", "---:"])
    return (t1 + "\n\n" + t2 + f"\n\nConverged: {data['converged']} ({data['reason']}); wall "
            f"{data['wall_s']:.0f} s, {data['forward_evaluations']} forward and {data['gradient_evaluations']} "
            "Jacobian evaluations of the model.")


def _fragmentation(data):
    """``benchmarks/fragmentation_convergence.py`` output: one row per run."""
    out = []
    for r in data["runs"]:
        if "error" in r:
            m = re.search(r"t = ([0-9.]+) us", r["error"])
            why = r["error"].split(" at ")[0]
            out.append([f"{r['spacing_mm']:g}", r["seed"], f"stopped at {m.group(1)} µs ({why})" if m else
                        "stopped: " + r["error"][:80]] + ["–"] * 6 + [f"{r['wall_s']:.0f} s" if "wall_s" in r else "–"])
            continue
        grady = r.get("grady_count")
        out.append([f"{r['spacing_mm']:g}" + (" (Δt/2)" if r.get("dt_half") else ""), r["seed"],
                    r["pieces"], _g(r.get("first_failure_us")), _g(r.get("hoop_strain_at_failure")),
                    _g(r.get("strain_rate_per_s")), _g(r.get("mott_count")),
                    f"{_g(grady[1])}–{_g(grady[0])}" if grady else "–",
                    f"{100 * r['energy_balance_max_rel']:.2f} %", f"{r['wall_s']:.0f} s, {_g(r['particle_steps_per_s'])}"])
    head = ["spacing (mm)", "seed", "pieces", "first failure (µs)", "hoop strain there", "ε̇ there (1/s)",
            "Mott count", "Grady count (Γ 2e5–1e4 J/m²)", "energy balance", "wall, particle-steps/s"]
    return _table(head, out, ["---:", "---:", "---", "---:", "---:", "---:", "---:", "---", "---:", "---"])


def _memory_per_particle(data):
    """``benchmarks/memory_per_particle.py`` output: totals per particle, then each run's largest arrays."""
    head = ["dtype", "N", "K", "C", "state", "contact list", "geometry", "XLA arguments", "XLA outputs",
            "XLA temporaries", "aliased"]
    rows = []
    for r in data["runs"]:
        t, x = r["totals_per_particle"], r["xla_per_particle"]
        rows.append([r["dtype"], r["N"], r["K"], r["contact_slots"]]
                    + [f"{t[k]:.0f} B" for k in ("state", "clist", "geom")]
                    + [f"{x.get(k, 0):.0f} B" for k in ("argument_size_in_bytes", "output_size_in_bytes",
                                                      "temp_size_in_bytes", "alias_size_in_bytes")])
    out = [_table(head, rows, ["---"] + ["---:"] * 10)]
    for r in data["runs"]:
        big = sorted(r["arrays"], key=lambda a: -a["bytes"])[:10]
        out.append(f"\n\nLargest arrays, {r['dtype']} (bytes per particle, per slot):\n\n" + _table(
            ["array", "shape", "dtype", "B / particle", "B / slot"],
            [[f"`{a['array']}`", "×".join(map(str, a["shape"])), a["dtype"], f"{a['per_particle']:.0f}",
              f"{a['per_slot']:.1f}" if a["per_slot"] is not None else "–"] for a in big],
            ["---", "---", "---", "---:", "---:"]))
    return "".join(out)


def _contact_cost(data):
    """``benchmarks/contact_cost.py`` output: the block with contact on and off."""
    head = ["N", "dtype", "timed steps", "s/step off", "s/step on", "rebuilds", "on / off rate", "bucket slots",
            "peak RSS off / on MB"]
    rows = [[r["N"], r["dtype"], r["steps"], f"{r['s_per_step_off']:.4f}", f"{r['s_per_step_on']:.4f}", r["rebuilds"],
             f"**{r['ratio']:.2f}**", r["cell_capacity"], f"{r['peak_rss_MB_off']:.0f} / {r['peak_rss_MB_on']:.0f}"]
            for r in data["rows"]]
    return _table(head, rows, ["---:", "---"] + ["---:"] * 7) + f"\n\n({data['machine']})"


def _taylor(data):
    """``benchmarks/taylor_resolution.py`` output: one row per suspect and spacing."""
    head = ["variant (keys changed)", "spacing (mm)", "particles", "final length (mm)", "length, extent (mm)",
            "footprint radius (mm)", "footprint, extent (mm)", "max plastic strain", "energy balance",
            "column inversions", "wall time (s)", "particle-steps/s"]
    f = lambda v, fmt: "—" if v is None else format(v, fmt)  # noqa: E731
    rows = []
    for r in data["rows"]:
        name = r["variant"] + (" (" + ", ".join(f"`{k} = {v}`" for k, v in r["sets"].items()) + ")" if r["sets"] else "")
        if r.get("error"):
            rows.append([name, f"{r['spacing_mm']:g}", "", f"stopped: {r['error']}"] + [""] * 8)
            continue
        rows.append([name, f"{r['spacing_mm']:g}", r["particles"], f"{r['final_length_mm']:.2f}",
                     f(r.get("final_length_extent_mm"), ".2f"), f"{r['footprint_radius_mm']:.2f}",
                     f(r.get("footprint_radius_extent_mm"), ".2f"), f"{r['max_plastic_strain']:.2f}",
                     f"{100 * r['energy_balance']:.2f} %", f"{r['column_inversions']:.3f}", f"{r['wall_s']:.0f}",
                     f"{r['particle_steps_per_s']:.1e}"])
    ref, fe = data["reference"], data["reference_fe_study"]
    rows.append(["DYNA3D reference", "", "", f"{ref['final_length_mm']:.2f}", "", f"{ref['footprint_radius_mm']:.2f}",
                 "", f"{ref['max_plastic_strain']:.2f}", "", "0", "", ""])
    rows.append([f"CalculiX C3D8R, {' / '.join(map(str, fe['elements']))} elements, extrapolated", "", "",
                 " / ".join(map(str, fe["final_length_mm"])) + f", {fe['extrapolated_length_mm']}", "",
                 " / ".join(map(str, fe["footprint_radius_mm"])) + f", {fe['extrapolated_footprint_mm']}", "", "", "",
                 "0", "", ""])
    return _table(head, rows, ["---", "---:"] + ["---:"] * 10) + f"\n\n({data['machine']})"


def _joint(data):
    """``python -m calibration.joint ... --singles`` output (joint.json): the joint fit, each shot alone, the starts."""
    f = data["fitted"]
    rows = [["joint, %d shots" % len(data["shots"]),
             f"{_g(f['spall_strength']['value'], 4)} ± {_g(f['spall_strength']['stderr'], 2)}",
             f"{_g(f['d_crit']['value'], 4)} ± {_g(f['d_crit']['stderr'], 2)}",
             f"{data['correlation_sigma_dcrit']:+.2f}", f"{data['cost']:.4e}"]]
    for sh in data["shots"]:
        one = sh.get("single_fit")
        if one:
            rows.append([f"{sh['label']} alone",
                         f"{_g(one['spall_strength'], 4)} ± {_g(one['spall_strength_stderr'], 2)}",
                         f"{_g(one['d_crit'], 4)} ± {_g(one['d_crit_stderr'], 2)}", "", f"{one['cost']:.4e}"])
    t1 = _table(["fit", "Σ (GPa)", "D_crit (cm)", "corr(Σ, D_crit)", "cost (GPa²)"], rows,
                ["---", "---:", "---:", "---:", "---:"])
    starts = [[st["start"] + (" (chosen)" if st["start"] == data.get("chosen_start") else ""),
               _g(st["spall_strength"], 4), _g(st["d_crit"], 4), f"{st['cost']:.6e}", st["iterations"]]
              for st in data.get("starts", [])]
    t2 = _table(["joint LM from", "Σ (GPa)", "D_crit (cm)", "cost (GPa²)", "iterations"], starts,
                ["---", "---:", "---:", "---:", "---:"])
    return (t1 + "\n\n" + t2 + f"\n\n`{data.get('command', '')}`; wall {data['wall_s']:.0f} s "
            f"({data.get('machine', {}).get('cpus', '?')} CPUs), {data['iterations']} iterations of the chosen "
            "start.")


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
    elif data.get("benchmark") == "taylor_resolution":
        body = _taylor(data)
    elif data.get("benchmark") == "contact_cost":
        body = _contact_cost(data)
    elif "rows" in data:
        body = _scaling(data)
    elif "linearised_bias" in data:
        body = _fit_resolution(data)
    elif "per_truth" in data:
        body = _coverage(data)
    elif "fitted" in data and "levels" in data:
        body = _fit_json(data)
    elif data.get("benchmark") == "memory_per_particle":
        body = _memory_per_particle(data)
    elif "shots" in data and "starts" in data:
        body = _joint(data)
    elif "piece_mass_of_rho_t_lc" in data:
        body = _fragmentation(data)
    else:
        raise ValueError(f"docs/hooks.py: no table renderer for {rel}")
    return body + f"\n\n*(rendered from `{rel}`)*"
