# The documentation site: `mkdocs build --strict` (part of the README's test command) writes it
# to site/. The pages are docs/*.md; the Python API page is generated from the docstrings and
# the stubs (mkdocstrings).
site_name: bimanual
site_description: Coordinated dual-arm manipulation in Rust with a Python API
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting around:
      - How it fits together: architecture.md
      - Scenarios: scenarios.md
      - Controllers in your loop: controllers.md
      - Your own robot: robots.md
      - The built-in humanoid: humanoid.md
  - Physics and results:
      - Physics: physics.md
      - Results beside the paper: results.md
  - Logs and studies:
      - Logs in Foxglove: logging.md
      - Sweeps and Monte Carlo: sweeps.md
  - Gallery: gallery.md
  - Python API: api.md
  - Speed: benchmarks.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: warn
