"""The docs site builds (``mkdocs build --strict``: a broken reference, a
missing module or a bad notebook is an error), every page is in its nav, the
README stays a short front door, the measured tables are on their pages (the
ones with a JSON source rendered from it by ``docs/hooks.py``), and the
notebooks it shows are committed executed, without errors.

The build does not execute the notebooks (all of them take minutes): it shows
them as committed, with the outputs ``docs/execute_notebooks.py`` left;
``tests/test_notebooks.py`` executes them separately.
"""

import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
README_MAX_LINES = 250


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_committed_with_outputs(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code and all(c.get("execution_count") for c in code), \
        f"{path.name}: not executed (docs/execute_notebooks.py)"
    assert not [o for c in code for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert any(o.get("output_type") in ("display_data", "execute_result") for c in code for o in c.get("outputs", []))


def test_readme_is_short():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES}): move detail to docs/"


def _nav_files(nav):
    for item in nav:
        if isinstance(item, str):
            yield item
        elif isinstance(item, dict):
            for v in item.values():
                yield from (_nav_files(v) if isinstance(v, list) else [v])


def test_every_page_in_nav():
    yaml = pytest.importorskip("yaml")

    class Loader(yaml.SafeLoader):  # mkdocs.yml may hold !!python/name tags
        pass

    Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda loader, suffix, node: None)
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=Loader)
    in_nav = set(_nav_files(config["nav"]))
    pages = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").glob("*.md")}
    assert pages - in_nav == set(), "pages not in mkdocs.yml's nav"
    missing = {f for f in in_nav if not (ROOT / "docs" / f).exists()}
    assert missing == set(), "nav entries without a page"


def test_no_lab_notebook_in_prose():
    """The README and the docs pages describe the code and its results, not
    the history of how they were made."""
    patterns = {
        "issue reference": r"\bissue #\d",
        "a developer's machine path": r"/work/",
        "a date": r"\b20\d\d-[01]\d-[0-3]\d\b",
        "a commit hash": r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b",
        "the old spec name": r"\bSPE[C] §",  # (bracketed: a sed of the name leaves it)
    }
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = path.read_text()
        for what, pattern in patterns.items():
            hits = re.findall(pattern, text)
            assert not hits, f"{path.name}: {what}: {hits[:3]}"


def test_package_comments_cite_no_issue_numbers():
    """The package's and the calibration's comments and docstrings keep the
    why, not the issue that asked for it (the API reference renders them)."""
    for folder in ("jaxsph", "calibration"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in (".py", ".toml"):
                hits = re.findall(r"\bissues? #\d+", path.read_text(encoding="utf-8"))
                assert not hits, f"{path.relative_to(ROOT)}: {hits[:3]}"


def test_theory_sections_match_code_references():
    """The code cites "theory §N"; docs/theory.md has exactly those sections."""
    sections = set(re.findall(r"^## (\d+)\. ", (ROOT / "docs" / "theory.md").read_text(), re.M))
    assert sections == {str(n) for n in range(9)}
    cited = set()
    for folder in ("jaxsph", "calibration", "benchmarks", "tests"):
        for path in (ROOT / folder).rglob("*.py"):
            cited |= set(re.findall(r"theory §(\d+)", path.read_text()))
    assert cited <= sections, f"cited sections without a heading: {sorted(cited - sections)}"


def test_docs_build(tmp_path):
    for mod in ("mkdocs", "mkdocstrings", "mkdocs_jupyter", "material"):
        pytest.importorskip(mod)
    path = [str(ROOT)] + ([os.environ["PYTHONPATH"]] if "PYTHONPATH" in os.environ else [])
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "PYTHONPATH": os.pathsep.join(path)}
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    site = tmp_path / "site"

    def page(name):
        return (site / name / "index.html").read_text()

    home = (site / "index.html").read_text()
    text = re.sub(r"<[^>]+>", "", home)  # highlighted code is split into spans
    assert "The two commands" in text and "bash .ci/run" in text  # the README
    assert "img/ring_fragments.png" in home and (site / "img" / "ring_fragments.png").exists()
    assert 'href="guide/#python-api"' in home  # its links into docs/ resolve

    api = page("output")
    assert "RunWriter" in api and "write_xdmf" in api  # the API reference from the docstrings
    for name, module in [("api_core", "jaxsph.builder"), ("api_core", "jaxsph.config"),
                         ("api_core", "jaxsph.state"), ("api_core", "jaxsph.estimate"),
                         ("api_damage", "jaxsph.damage.growth"), ("api_materials", "jaxsph.materials"),
                         ("api_sph", "jaxsph.sph.kernels"), ("api_time", "jaxsph.time.step")]:
        assert module in page(name), (name, module)

    theory = page("theory")
    assert 'id="5-fracture-inter-particle-bond-damage-thesis-7-8"' in theory and "arithmatex" in theory

    validation = page("validation")
    assert "<th>tolerance</th>" in validation and "<th>measured</th>" in validation  # the test table
    assert "Panov pmma_3 plateau vs impedance matching" in validation and "0.998 GPa" in validation

    # a table rendered at build time from a benchmark script's JSON, with a value from that JSON
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import hooks
    finally:
        sys.path.pop(0)
    bench = page("benchmarks")
    peer = json.loads((ROOT / "benchmarks" / "peer_lammps.json").read_text())
    two_ranks = next(r for r in peer if r.get("ranks") == 2)
    assert "rendered from <code>benchmarks/peer_lammps.json</code>" in bench
    cells = re.findall(r"<td[^>]*>([^<]*)</td>", bench)
    assert hooks._g(two_ranks["s_per_step"]) in cells
    scaling = json.loads((ROOT / "benchmarks" / "scaling_f32_1e6.json").read_text())
    assert hooks._g(scaling["rows"][-1]["s_per_step"]) in cells
    assert "<!-- table:" not in bench  # every placeholder was replaced

    for nb in NOTEBOOKS:
        html = page(f"notebooks/{nb.stem}")
        assert "jp-OutputArea" in html or "output_area" in html, nb.name  # rendered with outputs
