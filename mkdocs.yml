# The documentation site: `make docs` (mkdocs build --strict) writes it into site/.
site_name: sc-gym
site_description: Motion-control benchmark of the motor-driven flexible slider-crank mechanism under impact
docs_dir: docs
site_dir: site
strict: true
# every broken link or anchor is a warning, so --strict fails on it
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# docs/ also holds the scripts that draw its figures; they are not pages
exclude_docs: |
  *.py
  __pycache__/

# images of results/ (written by the jobs, e.g. `make evaluate`) are served from there, not copied
hooks:
  - docs/hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Design:
      - Architecture: architecture.md
      - The model: model.md
      - Simulation: simulation.md
      - Controllers: controllers.md
      - The environment: env.md
  - Results:
      - Agents and evaluation: agents.md
      - Speed: speed.md
      - Fidelity and validity: fidelity.md
      - The optimal-control oracle: oracle.md
      - Reproducing the paper: paper.md
  - API reference:
      - Overview: api/index.md
      - sc_gym.physics: api/physics.md
      - sc_gym.simulation: api/simulation.md
      - sc_gym.oracle: api/oracle.md
      - baselines: api/baselines.md
      - sc_gym.env: api/env.md
      - agents: api/agents.md
      - sc_gym.apps: api/apps.md
