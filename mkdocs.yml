site_name: mjnmpc
site_description: Fuzzy NMPC for path tracking and obstacle avoidance on redundant arms, with MuJoCo as the plant and CasADi as the planner.
repo_url: https://github.com/mjnmpc/mjnmpc
docs_dir: docs
site_dir: site
strict: true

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
  - pymdownx.highlight
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guide:
      - Scenario files: guide/scenarios.md
      - Commands: guide/cli.md
      - Python API: guide/api.md
      - Bring your own arm: guide/arms.md
      - Sweeps: guide/sweeps.md
      - Figures and video: guide/figures-video.md
      - Robustness: guide/robustness.md
  - Results:
      - Reproducing the paper: results/paper.md
      - The fuzzy claim, mapped: results/claim-map.md
      - Benchmarks: results/benchmarks.md
  - Design:
      - The layers: design/layers.md
      - The solver: design/solver.md
      - Choices where the paper is silent: design/choices.md
  - API reference:
      - mjnmpc: reference/mjnmpc.md
      - Scenarios: reference/scenario.md
      - Robots: reference/robot.md
      - Models: reference/model.md
      - Control: reference/control.md
      - Simulation and logs: reference/sim.md
      - Figures and video: reference/viz.md
      - Studies: reference/studies.md
  - Changelog: changelog.md
