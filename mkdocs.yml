# The documentation site: `pip install ".[docs]" && mkdocs build --strict` (docs/site.md).
site_name: formation
site_description: Design and tune swarm formation controllers that fly around obstacles
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

hooks:
  - scripts/check_docs_examples.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.snippets:
      base_path: [!relative $config_dir]
      check_paths: true
  - pymdownx.superfences:
      custom_fences:
        - name: python
          class: python
          validator: !!python/name:markdown_exec.validator
          format: !!python/name:markdown_exec.formatter
        - name: bash
          class: bash
          validator: !!python/name:markdown_exec.validator
          format: !!python/name:markdown_exec.formatter

plugins:
  - search
  - markdown-exec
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
            show_if_no_docstring: true
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]

nav:
  - Home: index.md
  - Guide:
      - The Python API: python-api.md
      - Commands: commands.md
      - Scenarios: scenarios.md
      - Figures and reports: figures.md
  - Studies:
      - The paper, reproduced: paper.md
      - Faithful and sensible: faithful-sensible.md
      - Robust design, the study: robust-study.md
      - The safety filter, the study: safety-study.md
      - Vehicles: vehicles.md
      - Flying on RotorPy: flight.md
      - The trade-off: pareto.md
      - Performance: performance.md
  - Reference:
      - Robust design: robust.md
      - The safety filter: safety.md
      - Stability analysis: analysis.md
      - Plug-ins: plugins.md
      - Architecture: architecture.md
  - API reference:
      - api/index.md
      - Entry points and results: api/entry-points.md
      - formation.interfaces: api/interfaces.md
      - formation.params: api/params.md
      - formation.kernels: api/kernels.md
      - formation.testing: api/testing.md
      - Errors: api/errors.md
  - About this site: site.md
