# The documentation site: `python -m mkdocs build --strict` (offline; .ci/run builds it).
# MkDocs + Material + mkdocstrings: Markdown pages like the README, API pages made from the
# docstrings, and a build that needs no network (no plugin here fetches anything).
site_name: FreePistonStart
site_description: Starting a free-piston linear engine-generator by mechanical resonance, as a Gymnasium benchmark
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false            # the system fonts: a page fetches nothing when it is read offline
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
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
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

# Everything under docs/ that is not a page of the site: result files, policies, and the history notes that CHANGELOG.md folds in.
exclude_docs: |
  results/
  policies/
  results_history.md
  timing_history.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn

nav:
  - Home: index.md
  - Install: install.md
  - Environments:
      - envs/index.md
      - envs/FreePistonStart-v0.md
      - envs/FreePistonStartRandomized-v0.md
      - envs/FreePistonStartSquareWave-v0.md
      - envs/FreePistonStart60V-v0.md
      - envs/FreePistonStartGeneralization-v0.md
      - envs/FreePistonStartRig-v0.md
      - envs/FreePistonStartGeneralizationRig-v0.md
      - envs/FreePistonStartShaped-v0.md
  - Plant model:
      - plant/index.md
      - plant/parameters.md
      - plant/validation.md
  - Benchmark:
      - benchmark/protocol.md
      - benchmark/optimal.md
      - benchmark/standard-algorithms.md
  - Guide:
      - guide/starters.md
      - guide/learned.md
      - guide/training.md
      - guide/policy-files.md
      - guide/sweeps.md
      - guide/performance.md
      - guide/extending.md
      - guide/your-agent.md
      - guide/security.md
      - guide/limitations.md
  - Research notes:
      - research/index.md
      - research/first_push.md
      - research/energy_shaping.md
      - research/learned.md
      - research/plant.md
      - research/optimal_reference.md
  - API reference:
      - reference/index.md
      - reference/plant.md
      - reference/envs.md
      - reference/config.md
      - reference/optimal.md
      - reference/evaluation.md
      - reference/agents.md
