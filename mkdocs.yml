site_name: dedae
site_description: Time-dependent electromechanical instability of a viscoelastic dielectric-elastomer balloon
docs_dir: docs
site_dir: outputs/site
theme:
  name: readthedocs
  navigation_depth: 3
  highlightjs: false   # highlight.js would come from a CDN: the site is self-contained, readable offline
exclude_docs: |
  gallery/*.md
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - The model: model.md
  - The numerics: numerics.md
  - Config reference: config.md
  - Archives: archive.md
  - Command line: cli.md
  - Python API: api.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
