# The documentation site: the guides in docs/ and an API reference that mkdocstrings builds
# from the docstrings (read statically by griffe, nothing is imported). CI builds it with
# `mkdocs build --strict`, so a warning fails the build.
site_name: vesselsim
site_description: A differentiable JAX simulator of an offshore crane vessel
strict: true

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
  - Guides:
      - The case study and its outputs: guides/case-study.md
      - DP runs: guides/dp-runs.md
      - Lowering and the winch: guides/lowering.md
      - Wind: guides/wind.md
      - Tuning (DP, crane, heave compensator): guides/tuning.md
      - Identification: guides/identification.md
      - Monte Carlo and operability: guides/monte-carlo.md
      - "Past one core: Dask and Slurm": guides/cluster.md
      - Input checks and exit codes: guides/inputs.md
      - Performance: guides/performance.md
  - Model layout: layout.md
  - Benchmarks: benchmarks.md
  - API reference:
      - Overview: api/index.md
      - Rigid multibody and ports: api/multibody.md
      - Hydrodynamics: api/hydro.md
      - Wind: api/wind.md
      - Thrusters, wire and winch: api/actuators.md
      - Control: api/control.md
      - The model and its solves: api/system.md
      - Reference configuration: api/reference.md
      - Studies: api/studies.md
      - Other exports: api/other.md
      - tuning: api/tuning.md

# The hook turns the `<!-- exports ... -->` lines of the API pages into one entry per name
# of vesselsim/__init__.py's _EXPORTS; it is not a page.
hooks:
  - docs/hooks/api_exports.py
exclude_docs: |
  hooks/

extra:
  # true: a public name without a docstring fails the strict build.
  api_require_docstrings: true

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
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
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            heading_level: 3
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            show_if_no_docstring: true
            show_submodules: false
            filters: ["!^_"]

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
