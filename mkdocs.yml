# The documentation site: docs/ as pages, and an API reference generated from the
# numpydoc docstrings by mkdocstrings. `mkdocs build --strict` (CI) fails on a broken
# link, a page missing from the nav, or a reference that does not resolve.
site_name: speechbandit
site_description: A robot learns how to speak (speech rate x verbosity) online, with Thompson sampling.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    primary: indigo
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            # The numpydoc docstrings' Sphinx roles (:class:`...`) become cross-references.
            extensions:
              - scripts/griffe_sphinx_roles.py:SphinxRoles
            # attrs classes document their fields as Parameters, which griffe cannot see
            # in a signature attrs writes at run time.
            docstring_options:
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
nav:
  - Home: index.md
  - Guide:
      - API conventions: conventions.md
      - Architecture: architecture.md
      - Policies: policies.md
      - Writing your own policy: own-policy.md
      - Context: contextual.md
      - Rewards: rewards.md
      - Simulation: simulation.md
      - The ledger: ledger.md
      - Integrating a robot: integrating.md
      - The robot: robot.md
      - Perception (camera, speech): perception.md
      - A fleet of robots: fleet.md
      - The demo: demo.md
      - Testing your plug-ins: testing.md
      - Contributing: contributing.md
  - Adapters:
      - Sota driver: adapters-sota.md
      - Sota bridge protocol: sota-protocol.md
      - Speech synthesis: adapters-tts.md
      - Responders (GPT): adapters-gpt.md
      - Reward console: console.md
  - Analysis:
      - Study design: study-design.md
      - Study analysis: analysis.md
      - Interaction table: interaction-table.md
  - Benchmarks: benchmarks.md
  - API reference:
      - speechbandit: reference/speechbandit.md
      - Policies: reference/policies.md
      - Context: reference/context.md
      - Rewards: reference/rewards.md
      - Ledger: reference/ledger.md
      - Simulation: reference/sim.md
      - Analysis: reference/analysis.md
      - Robot: reference/robot.md
      - Fleet: reference/fleet.md
      - Adapters: reference/adapters.md
      - Perception: reference/perception.md
      - Console: reference/console.md
      - Testing kit: reference/testing.md
      - Errors and checks: reference/errors.md
