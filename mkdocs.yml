site_name: jaxuw
site_description: Simulate and tune adaptive neural-network controllers of underwater robot arms, in JAX
repo_name: jaxuw
docs_dir: docs
strict: true
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Simulate: guide/simulate.md
      - Tune: guide/tune.md
      - Compare, plot, reproduce the paper: guide/compare.md
      - Configuration: guide/configuration.md
      - Your own arm: guide/your-arm.md
      - Robust tuning: guide/robust.md
      - n-link arms: guide/nlink.md
      - Devices and scaling out: guide/scaling.md
      - The program cache: guide/cache.md
      - Run directories and resuming: guide/runs.md
      - Step size and precision: guide/accuracy.md
      - Python API: guide/python.md
      - Notebooks: guide/notebooks.md
  - Reference:
      - Configuration: reference/configuration.md
      - API: reference/api.md
  - Model and studies:
      - The model: MODEL.md
      - Reproducing the paper: REPORT.md
      - Calibration study: CALIBRATION.md
      - Digital control study: DIGITAL.md
      - Robust tuning study: robust/REPORT.md
  - Performance: performance.md
  - Development: development.md
  - Changelog: changelog.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 3

validation:
  nav:
    omitted_files: info
  links:
    not_found: warn
    anchors: warn
