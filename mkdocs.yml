# The handbook: `.venv/bin/mkdocs build --strict` (tests/test_docs.py runs it), or `mkdocs serve`.
site_name: hopper suite handbook
site_description: ROS 2 software for moving-mass hopping robots with parallel elasticity
docs_dir: docs
site_dir: build/site
theme: mkdocs
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
nav:
  - Home: index.md
  - Set-up and the workspace: setup.md
  - The model: model.md
  - The paper's results: paper.md
  - The node graph and ROS 2 use: ros2.md
  - The control loop: control.md
  - Real time: realtime.md
  - The hardware link: hardware.md
  - Wire protocol: wire_protocol.md
  - Studies: studies.md
  - Architecture: architecture.md
  - Trajectory file format: trajectory_format.md
  - Benchmarks: benchmarks.md
