site_name: imfurn
site_description: Learn to open furniture from one demonstration and plan a mobile manipulator's whole-body motion (IM-model).
docs_dir: docs
site_dir: docs/_build
strict: true
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Concepts: concepts.md
  - File formats: formats.md
  - Describing a robot: robots.md
  - Writing a kind plugin: plugin-guide.md
  - Opening in closed loop: control.md
  - The model store: store.md
  - API reference: api.md
  - Architecture: architecture.md
  - Benchmarks: benchmarks.md
exclude_docs: |
  _bench_*.md
