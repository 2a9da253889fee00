# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (live preview) or
# `mkdocs build --strict` (into site/, which .ci/run builds so that a broken link fails CI).
site_name: spin-bench
site_description: A benchmark suite for decentralised swarm coordination built around the SPIN paper
docs_dir: docs
# The Griffe extension the API pages are built with is code, not a page.
exclude_docs: |
  extensions/
site_dir: site
strict: true
# Every page in the navigation, every link and every #anchor resolved, or the strict build fails.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

nav:
  - Home: index.md
  - Environments: envs.md
  - Policies:
      - SPIN: spin.md
      - The frozen mapper: mapper.md
      - Clique MPS vs enumeration: tensor_core.md
      - Classical baselines: baselines.md
  - Training:
      - MAPPO: mappo.md
      - BenchMARL: benchmarl.md
      - Stable-Baselines3: sb3_example.md
  - Leaderboard: leaderboard.md
  - Architecture: architecture.md
  - API reference:
      - spin_envs: api/spin_envs.md
      - spin_policies: api/spin_policies.md
      - mappo_training: api/mappo_training.md
      - leaderboard: api/leaderboard.md

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          # Read from the source's syntax trees: building the reference imports nothing (no torch).
          paths: [.]
          options:
            # The docstrings' Sphinx roles (:func:`x`) as links to the objects' entries.
            extensions:
              - docs/extensions/sphinx_roles.py:SphinxRoles
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            heading_level: 2
