# The documentation site: `make docs` builds it into build/site with `mkdocs build --strict` (a warning fails the
# build; .ci/run runs it). The API reference is read from the docstrings by mkdocstrings without importing the code.
site_name: dpbench
site_description: A fast, exact harness for the double-pendulum swing-up (RealAIGym / AI Olympics), with MC-PILCO
docs_dir: docs
site_dir: build/site
# MC-PILCO's records (training runs, grids: data, not pages) stay out of the site
exclude_docs: |
  notebook/mcpilco/records/
theme:
  name: readthedocs
  navigation_depth: 3

nav:
  - Home: index.md
  - User guide: guide.md
  - Writing a controller: controllers.md
  - Registered controllers: registered.md
  - Stages: stages.md
  - Leaderboard: leaderboard.md
  - MC-PILCO: mcpilco.md
  - Learning a robot: learning.md
  - Exactness: exactness.md
  - Speed: speed.md
  - Trust boundary and limits: trust.md
  - Reproducibility: reproducibility.md
  - Architecture: architecture.md
  - Python API reference: api.md
  - Notebook:
      - notebook/index.md
      - notebook/2026-12-14-speed.md
      - notebook/2026-12-16-speed.md
      - notebook/2026-12-21-speed.md
      - notebook/2026-12-22-speed.md
      - notebook/2026-12-22-stage-scores.md
      - notebook/2026-12-21-test-suite-times.md
      - notebook/2026-12-22-mcpilco-rounds.md
      - notebook/mcpilco/2026-12-22-trained-policies.md
      - notebook/mcpilco/deployments.md
      - notebook/mcpilco/training.md
      - notebook/2026-12-24-hw-passive-motor.md
      - notebook/2026-12-24-learning-through-the-robot.md
      - notebook/2026-12-24-acrobot-recipe-attempts.md
      - notebook/2026-12-24-acrobot-faster-swing-up.md
      - notebook/2026-12-24-switch-where-the-robot-held.md
      - notebook/2026-12-24-keep-a-trial-that-held.md
      - notebook/2026-12-24-one-api.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.snippets:
      base_path: [!relative $config_dir/leaderboard/tables]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
