# The docs site: `mkdocs build`.  The home page is the README (docs/hooks.py
# renders it); one page per topic under docs/; measured tables with a JSON
# source are rendered from it (docs/hooks.py); the API reference comes from the
# docstrings (mkdocstrings); the notebooks are shown as committed, with their
# outputs (mkdocs-jupyter, not executed here: docs/execute_notebooks.py).
site_name: jaxsph
site_description: Differentiable Total-Lagrangian SPH for metals under shock (JAX)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, toc.follow]
hooks:
  - docs/hooks.py
exclude_docs: |
  *.py
  notebooks/fit_nb03/
nav:
  - Home: index.md
  - User guide: guide.md
  - Theory: theory.md
  - Models: models.md
  - Problems: problems.md
  - Calibration: calibration.md
  - Validation: validation.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - API reference:
      - Python API and command line: api.md
      - Configuration, state, builder: api_core.md
      - SPH machinery: api_sph.md
      - Materials: api_materials.md
      - Damage and fragments: api_damage.md
      - Time stepping, solvers, boundaries: api_time.md
      - Devices, ensembles, restart: api_parallel.md
      - Output files: output.md
  - Notebooks:
      - Plate impact: notebooks/01_plate_impact.ipynb
      - Spall: notebooks/02_spall.ipynb
      - Calibrating spall: notebooks/03_calibrate_spall.ipynb
      - Strength models: notebooks/04_materials.ipynb
      - Mock–Holt: notebooks/05_mock_holt.ipynb
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
