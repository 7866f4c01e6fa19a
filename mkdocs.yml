site_name: csfc
site_description: Scallop-driven five-axis finishing paths on curvilinear space-filling curves
repo_name: csfc
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - content.code.annotate
  palette:
    - scheme: default
      primary: blue grey
# The sybil conftest and the example plugin packages live in docs/ so the
# tutorials and their code stay together; they are not pages.
exclude_docs: |
  conftest.py
  __pycache__/
  examples/
markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences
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
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Algorithms: algorithms.md
  - Table 1, measured: table1.md
  - Performance: performance.md
  - Mutation testing: mutation.md
  - Tutorials:
      - Reproduce Table 1: tutorials/table1.md
      - A trimmed surface from DXF: tutorials/dxf-islands.md
      - A path-strategy plugin: tutorials/path-plugin.md
      - A postprocessor plugin: tutorials/post-plugin.md
      - Your own machine: tutorials/machine-file.md
      - A tolerance sweep on Dask: tutorials/dask-sweep.md
  - Writing plugins: plugins.md
  - Reference:
      - Pipeline stages: pipeline.md
      - Job file: job-file.md
      - Command line: cli.md
      - Built-in plugins: plugin-reference.md
      - Hooks: hooks.md
      - API:
          - api/index.md
          - Geometry: api/geometry.md
          - Data model: api/model.md
          - Region: api/region.md
          - Plugin interfaces: api/interfaces.md
          - Option schemas: api/schema.md
          - Job files: api/job.md
          - Strip model: api/strip.md
          - Pipeline: api/pipeline.md
          - Compare and sweep: api/compare.md
          - Registry and errors: api/registry.md
