site_name: bellmanrl
site_description: Reinforcement learning from the Bellman equation to deep RL
docs_dir: docs
exclude_docs: |
  _hooks/
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default

hooks:
  - docs/_hooks/generate.py

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/_hooks/sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            show_submodules: true
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true

validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Tutorials:
      - Environments and models: tutorials/environments.md
      - Bring your own problem: tutorials/your-own-problem.md
      - Planning: tutorials/planning.md
      - Planning criteria: tutorials/planning-criteria.md
      - The lectures' worked examples: tutorials/lecture-examples.md
      - Tabular learning: tutorials/tabular.md
      - Tabular methods: tutorials/tabular-methods.md
      - Bandits: tutorials/bandits.md
      - Deep RL: tutorials/deep.md
      - The DQN family: tutorials/dqn-family.md
      - Many seeds at once: tutorials/many-seeds.md
      - DQN on Atari pixels: tutorials/atari.md
      - Agents in Python: tutorials/agents.md
      - Watching long work: tutorials/watching.md
      - Predictive maintenance: tutorials/maintenance.md
      - Experiments: tutorials/experiments.md
  - Reference:
      - Command line: reference/cli.md
      - What bellmanrl guarantees: guarantees.md
      - Python API: reference/api.md
      - API by package:
          - bellmanrl.mdp: reference/api/mdp.md
          - bellmanrl.envs: reference/api/envs.md
          - bellmanrl.planning: reference/api/planning.md
          - bellmanrl.tabular: reference/api/tabular.md
          - bellmanrl.deep: reference/api/deep.md
          - bellmanrl.maintenance: reference/api/maintenance.md
          - bellmanrl.experiments: reference/api/experiments.md
          - bellmanrl.viz: reference/api/viz.md
          - bellmanrl.stats: reference/api/stats.md
          - bellmanrl.runs: reference/api/runs.md
          - bellmanrl.errors: reference/api/errors.md
  - Benchmarks:
      - At a glance: benchmarks/index.md
      - Environments: benchmarks/envs.md
      - Planning: benchmarks/planning.md
      - Tabular learning: benchmarks/tabular.md
      - Start-up: benchmarks/startup.md
      - Predictive maintenance: benchmarks/maintenance.md
      - Deep RL: benchmarks/deep.md
      - Many seeds at once: benchmarks/seeds.md
      - Atari: benchmarks/atari.md
      - Experiments: benchmarks/experiments.md
  - Design decisions:
      - decisions/index.md
      - Models and environments:
          - decisions/stationary-distributions.md
          - decisions/robot-grid-defaults.md
          - decisions/configs.md
          - decisions/randomness.md
      - Planning:
          - decisions/stopping-rules.md
          - decisions/improper-policies.md
          - decisions/tie-breaking.md
          - decisions/large-models.md
          - decisions/omp-wait-policy.md
      - Tabular learning:
          - decisions/terminated-vs-truncated.md
          - decisions/two-execution-paths.md
          - decisions/tabular-algorithm-details.md
          - decisions/exact-values.md
      - Predictive maintenance:
          - decisions/maintenance-observation.md
          - decisions/maintenance-step-rules.md
          - decisions/maintenance-exact-model.md
          - decisions/maintenance-objective.md
      - Deep RL:
          - decisions/sb3-counts.md
          - decisions/resume.md
          - decisions/deep-evaluation.md
          - decisions/threads-and-denormals.md
          - decisions/many-seeds.md
          - decisions/hand-written-gradients.md
          - decisions/policy-gradient-details.md
          - decisions/batched-seeds-pg.md
          - decisions/zoo-translation.md
          - decisions/atari-pipeline.md
      - Experiments:
          - decisions/what-a-seed-scores.md
          - decisions/tuning-execution.md
          - decisions/tuning-durability.md
          - decisions/intervals.md
