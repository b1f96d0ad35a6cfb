# The documentation site: `make docs` serves it, `make test` builds it with --strict.
site_name: ClutterNav twin
site_description: A MuJoCo twin of a UR5e + Robotiq 3F removing objects from dense piles, the ClutterNav planner and a hardware bridge
docs_dir: docs
site_dir: site
copyright: Apache-2.0

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: blue grey

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_submodules: true
            members_order: source
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]

# A broken link or anchor fails `mkdocs build --strict`.
validation:
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Parts:
      - Twin and scenarios: twin.md
      - Removal skill: removal.md
      - Perception: perception.md
      - Critic and planner:
          - Planner and baselines: planner.md
          - The paper's critic (SAC): critic-sac.md
          - Dense labels and the set critic: critic.md
      - Evaluation: evaluation.md
      - Hardware:
          - A real cell, step by step: hardware.md
          - How the bridge works: hardware-design.md
          - Replay and identification: identification.md
      - Recordings: recordings.md
      - Episodes as a dataset: dataset.md
      - YCB objects: ycb.md
      - Scale-out on Ray: ray.md
      - Robustness: robustness.md
      - Fuzzing and the hostile run: fuzzing.md
  - Results:
      - results/index.md
      - The physical headline: results/headline.md
  - Development: development.md
  - API reference:
      - reference/index.md
      - twin.geometry: reference/twin.geometry.md
      - twin.sim: reference/twin.sim.md
      - twin.robot: reference/twin.robot.md
      - twin.perception: reference/twin.perception.md
      - twin.skill: reference/twin.skill.md
      - twin.rl: reference/twin.rl.md
      - twin.viz: reference/twin.viz.md
      - twin.dataset: reference/twin.dataset.md
      - policies: reference/policies.md
      - hardware.drivers: reference/hardware.drivers.md
      - hardware.emulate: reference/hardware.emulate.md
      - hardware.episode: reference/hardware.episode.md
  - Changelog and migration: changelog.md
