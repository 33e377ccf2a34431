site_name: nanopos
site_description: Nanometre positioning of friction-limited stages, on a simulator or a real stage over serial.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

# the reference pages (commands, spec and profile formats, JSON results) are generated from the
# installed nanopos when the site is built: docs/reference_pages.py
hooks:
  - docs/reference_pages.py

exclude_docs: |
  *.py
  __pycache__/
  reference/*-intro.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn

nav:
  - Home: index.md
  - Tutorials:
      - First positioning: tutorials/first-positioning.md
      - Commissioning your own stage: tutorials/commissioning.md
      - Diagnosing a measured record: tutorials/diagnosing.md
      - Going to a real stage: tutorials/real-stage.md
  - How-to guides:
      - Serial and the emulator: how-to/serial.md
      - Campaigns on Dask: how-to/campaigns.md
      - Resume and recover: how-to/resume-recover.md
  - Reference:
      - Commands: reference/commands/index.md
      - Spec format: reference/spec.md
      - Stage profiles: reference/profile.md
      - JSON results: reference/results.md
      - Files a run writes: reference/files.md
      - Serial protocol: protocol.md
  - Explanation:
      - The physics model: physics.md
      - The adaptive law: explanation/adaptive-law.md
      - The rest rule: explanation/rest-rule.md
      - Reconstructions: explanation/reconstructions.md
      - How diagnose works: explanation/diagnose.md
      - Diagnosis background: diagnosis.md
  - Validation:
      - The paper's claims: validation/paper.md
      - The EMPS record: validation/emps.md
      - Diagnose on test worlds: validation/diagnose-worlds.md
      - Below the sensor's step: validation/positioning-floor.md
  - Performance: performance.md
