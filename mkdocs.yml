# The documentation site: `make docs` builds it into build/site (strict: a broken link,
# anchor or reference fails the build; tests/test_docs.py builds it in `make test`).
site_name: beliefsim
site_description: Simulate 2D robots, estimate their state with Bayesian filters, and measure whether the filters tell the truth about their uncertainty.
docs_dir: docs
site_dir: build/site
strict: true
use_directory_urls: false
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
  palette:
    scheme: default
nav:
  - Home: index.md
  - Guide:
      - The seed scenarios: guide/seed-scenarios.md
      - Commands: guide/commands.md
      - Scenario files: guide/scenario-files.md
      - Your own world: guide/your-own-world.md
      - From Python, your own models: guide/python.md
      - Build the map (SLAM): guide/build-the-map.md
      - Tune a filter (sweeps): guide/sweeps.md
      - The animation: guide/animation.md
  - Tutorials:
      - The seed assignment: tutorials/01-the-seed-assignment.ipynb
      - Tune a filter: tutorials/02-tune-a-filter.ipynb
      - Your own data and model: tutorials/03-your-own-data.ipynb
      - Build the map: tutorials/04-build-the-map.ipynb
  - Reference:
      - The system and its maths: the-system.md
      - The run record: reference/run-record.md
      - Filters: reference/filters.md
      - Performance: reference/performance.md
      - The assignment's errata: reference/errata.md
      - Python API: reference/api.md
  - For developers:
      - Architecture: ARCHITECTURE.md
      - Layout: reference/layout.md
      - Decisions: decisions/index.md
plugins:
  - search
  - mkdocs-jupyter:
      # `make docs` runs the tutorials so their pages show every figure and table;
      # tests/test_docs.py builds without (make test runs the notebooks on their own)
      execute: !ENV [BELIEFSIM_DOCS_EXECUTE, false]
      allow_errors: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            show_source: false
            show_root_heading: true
            docstring_style: sphinx
            members_order: source
            filters: ["!^_"]
extra_css:
  - stylesheets/extra.css
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
validation:
  omitted_files: info  # the decision records: linked from decisions/index.md
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  # links to the repository's own files outside docs/ (bench/README.md, examples/):
  # tests/test_docs.py checks that each exists on disk
  not_found: info
exclude_docs: |
  tutorials/.ipynb_checkpoints/
