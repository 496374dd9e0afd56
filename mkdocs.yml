site_name: robots_nash
site_description: Robots seeking the Nash equilibrium of a noncooperative game with discrete-time communication
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
hooks:
  - docs/hooks/reference.py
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
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
exclude_docs: |
  hooks/
  scaling.json
not_in_nav: |
  scaling.md
validation:
  links:
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
nav:
  - Home: index.md
  - Getting started:
      - Install and first run: getting-started.md
      - The first run: guide/first-run.md
  - Tutorials:
      - tutorials/index.md
      - Your own game, to a video: tutorials/own-game.md
      - Your own graph, and radio range: tutorials/own-graph.md
      - Stepping a Simulation: tutorials/stepping.md
      - A PettingZoo policy: tutorials/pettingzoo-policy.md
      - The live viewer: tutorials/viewer.md
      - A sweep on Dask and Ray: tutorials/sweep.md
  - Guide:
      - Scenario files: guide/scenario-files.md
      - Command line: guide/command-line.md
      - Outputs of run: guide/outputs.md
      - Figures: guide/figures.md
      - Video: guide/video.md
      - Watch it live: guide/viewer.md
      - Robots in MuJoCo: guide/mujoco.md
      - Wheeled robots: guide/wheeled-robots.md
      - Communication efficiency: guide/communication-efficiency.md
      - Communication faults: guide/faults.md
      - Radio range: guide/radio-range.md
      - Safety: guide/safety.md
      - Swarms: guide/swarms.md
      - Aggregate estimator: guide/aggregate-estimator.md
      - Python API: guide/python-api.md
      - PettingZoo environment: guide/pettingzoo.md
      - Vector environment: guide/vector-env.md
      - Registering your own kind: guide/registering.md
  - Reference:
      - Scenario file: reference/scenario.md
      - Command line: reference/cli.md
      - Exit codes: reference/exit-codes.md
      - Registries: reference/registries.md
      - API:
          - reference/api/index.md
          - robots_nash (the common names): reference/api/top-level.md
          - Simulation and simulate: reference/api/simulation.md
          - RunOptions: reference/api/options.md
          - RunRecord, EventLog, TopologyLog: reference/api/record.md
          - Plants: reference/api/plant.md
          - Games: reference/api/games.md
          - Graphs: reference/api/graphs.md
          - Graphs that change: reference/api/topology.md
          - Communication schemes: reference/api/communication.md
          - Faults: reference/api/network.md
          - The NE solver: reference/api/nash.md
          - Theorem conditions: reference/api/theory.md
          - Registries: reference/api/registry.md
          - Config bases and field types: reference/api/fields.md
          - Safety filter: reference/api/safety.md
          - PettingZoo environment: reference/api/env.md
          - Scenario loading: reference/api/config.md
          - Errors: reference/api/errors.md
  - Theory:
      - Where the equations live: theory/paper-map.md
      - Where the paper is silent: theory/choices.md
      - The paper reproduced: theory/reproduced.md
  - Benchmarks:
      - benchmarks/index.md
      - 2026-12-24 The test suite on 2 cores: benchmarks/2026-12-24-test-suite.md
      - 2026-12-24 The cold compile: benchmarks/2026-12-24-cold-compile.md
      - 2026-12-24 The process's exit and the tests' warm-up: benchmarks/2026-12-24-exit-and-warm-up.md
      - 2026-12-24 The warm run: benchmarks/2026-12-24-warm-run.md
      - 2026-12-24 Wheeled robots: benchmarks/2026-12-24-diffdrive.md
      - 2026-12-24 Vector environment at a million agent-steps/s: benchmarks/2026-12-24-vector-env-1m.md
      - 2026-12-24 Vector environment without reference counts: benchmarks/2026-12-24-vector-env-refcounts.md
      - 2026-12-24 Vector environment: benchmarks/2026-12-24-vector-env.md
      - 2026-12-24 Aggregate estimator: benchmarks/2026-12-24-aggregate.md
      - 2026-12-24 One BLAS thread: benchmarks/2026-12-24-blas-threads.md
      - 2026-12-23 Loop against earlier trees: benchmarks/2026-12-23-loop.md
      - 2026-12-22 Safety filter: benchmarks/2026-12-22-safety.md
      - 2026-12-15 Loop, bench, rendering: benchmarks/2026-12-15-performance.md
      - 2026-12-15 Swarm scale: benchmarks/2026-12-15-swarm.md
      - 2026-12-15 Viewer: benchmarks/2026-12-15-viewer.md
      - 2026-12-15 Video layouts: benchmarks/2026-12-15-video.md
      - 2026-12-15 Environment: benchmarks/2026-12-15-env.md
      - 2026-12-15 Hostile use: benchmarks/2026-12-15-hostile.md
  - Guarantees: guarantees.md
  - Known limitations: limitations.md
  - Changelog: changelog.md
