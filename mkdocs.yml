# The documentation site: `pip install ".[docs]"` and `mkdocs build --strict` (tests/test_docs.py builds it).
site_name: ascentguide
site_description: Optimal ascent guidance for air-breathing (scramjet) launch vehicles
repo_url: https://github.com/ascentguide/ascentguide
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Guides:
      - The vehicle model: vehicle.md
      - The correction guidance: guidance.md
      - The closed loop: closed_loop.md
      - Robustness and faults: robustness.md
      - Monte Carlo campaigns: montecarlo.md
      - Missions of your own: missions.md
      - Write your own guidance law: own_law.md
      - Performance: performance.md
      - Architecture: architecture.md
  - Examples: examples.md
  - API reference: reference.md
markdown_extensions:
  - tables
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            filters: ["!^_"]
            heading_level: 3
