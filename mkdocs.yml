# The documentation site: `mkdocs build --strict` (in .ci/run and tests/test_docs_site.py), `mkdocs serve` to browse.
site_name: nhh_pin
site_description: Model, analysis and control of the nHH hybrid haptic device, built on Pinocchio
repo_name: nhh_pin
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false   # the built pages open from disk (file://) as well as from a server

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - toc.follow
  palette:
    primary: indigo

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          inventories: []
          options:
            extensions:
              - tools/griffe_sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
            summary: true

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The device: concepts/device.md
      - Frames, conventions, the tree and its closures: conventions.md
      - The paper's errata: paper-errata.md
      - Assumptions: assumptions.md
      - Pinocchio notes: pinocchio-notes.md
      - The realistic twin: realistic_twin.md
  - Tutorials:
      - Gravity compensation: tutorials/gravity-compensation.md
      - Rendering a wrench (torques_for_wrench): tutorials/torques-for-wrench.md
      - The haptic loop with a driver: tutorials/haptic-loop.md
      - Design synthesis: tutorials/design-synthesis.md
      - Designing for guarantees: synthesis_guarantees.md
      - Comparison with an SPM: tutorials/spm-comparison.md
      - "A wall the device can render, a handle that feels light": tutorials/zwidth-and-transparency.md
      - Bringing up the nHH on CANopen drives: tutorials/canopen-drives.md
      - Teleoperation: teleoperation.md
      - Position control (robotic mode): position_control.md
      - Identification and calibration: identification.md
      - "What wall the nHH can render: the 1-DoF theory": zwidth.md
      - "Transparency in free space": transparency.md
  - API reference:
      - api/index.md
      - nhh_pin: api/nhh_pin.md
      - nhh_pin.model: api/model.md
      - nhh_pin.kinematics: api/kinematics.md
      - nhh_pin.closed_chain: api/closed_chain.md
      - nhh_pin.control: api/control.md
      - nhh_pin.hardware: api/hardware.md
      - nhh_pin.analysis: api/analysis.md
      - nhh_pin.identification: api/identification.md
      - nhh_pin.teleop: api/teleop.md
      - nhh_pin.viz: api/viz.md
      - nhh_pin.cli: api/cli.md
      - nhh_pin.errors: api/errors.md
  - Testing: testing.md
  - Changelog: changelog.md
