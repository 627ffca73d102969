site_name: planner-service
site_description: Motion planning for mobile robots on ROS occupancy maps, served over zenoh and ROS 2
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The protocol: protocol.md
  - The service and its deployment: service.md
  - The robot side: robot.md
  - SLAM: slam.md
  - ROS 2 and Nav2: ros2.md
  - Benchmarks: benchmarks.md
  - Design: design.md
  - Hardening, tests and limits: hardening.md
not_in_nav: |
  /suite-results.md
  /generated/*.md
validation:
  links:
    not_found: warn
    anchors: warn
exclude_docs: |
  make_tables.py
