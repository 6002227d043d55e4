# The documentation site: `make docs` (or `.venv/bin/mkdocs serve` to browse it while editing).
# CI builds it with `mkdocs build --strict`: any warning (a broken link, a missing page or
# snippet) fails the build. Reference pages are generated at build time by docs/scripts/hooks.py.
site_name: safeswarm
site_description: Safe, decentralized control of a TurtleBot swarm with control barrier functions
docs_dir: docs
exclude_docs: |
  scripts/
  bench/notes/
  assets/katex/SOURCE.txt

validation: # broken links and anchors are warnings, so --strict fails on them
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  font: false # no web fonts: the site reads offline
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: light mode

plugins:
  - search

hooks:
  - docs/scripts/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - footnotes
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra_javascript:
  - assets/katex/katex.min.js
  - assets/katex/contrib/auto-render.min.js
  - javascripts/katex.js
extra_css:
  - assets/katex/katex.min.css
  - stylesheets/extra.css

nav:
  - Home: index.md
  - Architecture: architecture.md
  - Theory:
      - Overview and notation: theory/index.md
      - The unicycle and dynamic extension: theory/unicycle.md
      - Tracking law and gains: theory/tracking.md
      - Control barrier functions: theory/barriers.md
      - Deadlocks and the keep-right rule: theory/deadlock.md
      - Actuator limits and the QP: theory/limits.md
      - Vision pipeline: theory/vision.md
      - Braking CBF on hardware: theory/brake.md
      - Robust margins (latency, localization error): theory/robust.md
      - Spatial interest (who hears whom): theory/interest.md
  - Guides:
      - Run a scenario, read its report: guides/run.md
      - Write a scenario file: guides/scenarios.md
      - Over the network and in Docker: guides/network.md
      - Spawn an agent: guides/spawn.md
      - Watch the dashboard: guides/dashboard.md
      - Drive a real TurtleBot3: guides/turtlebot.md
      - Benchmark: guides/benchmark.md
  - Benchmarks (one run): BENCHMARKS.md
  - Decisions: decisions.md
  - Reference:
      - CLI: reference/cli.md
      - Wire contract: reference/wire.md
      - summary.json: reference/summary.md
