# The documentation site: `mkdocs build --strict` (extra twin[docs]); tests/test_docs_site.py
# builds it. No network is needed: no CDN scripts (equations are written as code), no plugins
# that fetch anything.
site_name: twin
site_description: Digital twin of a PMSM-driven flexible joint with the DOBC of Zhou, Lin and Yi
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            show_signature_annotations: false
            show_if_no_docstring: false
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
not_in_nav: |
  /examples/
  /campaigns/README.md
validation:
  links:
    absolute_links: info
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Physics and equations: physics.md
  - Scenario schema: scenario-schema.md
  - Interfaces: interfaces.md
  - Gallery: gallery.md
  - Reproduction report: reproduction/report.md
  - Campaigns:
      - Robustness: campaigns/robustness-summary.md
      - Sensitivity: campaigns/sensitivity-summary.md
  - Errata: errata.md
  - Background:
      - Conventions: conventions.md
      - Synthesis: synthesis.md
      - Planning: planning.md
      - Sensors: sensors.md
      - Log format: log-format.md
      - Experiment: experiment.md
      - Replay: replay.md
      - Performance: performance.md
  - Python API:
      - Overview: api/index.md
      - Configuration: api/config.md
      - Plant: api/plant.md
      - Control: api/control.md
      - Simulation: api/sim.md
      - Interfaces: api/interfaces.md
