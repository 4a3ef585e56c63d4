# The documentation site: `mkdocs serve` to read it, `mkdocs build --strict` (run by .ci/run)
# to check it; a dead link or a page missing from the navigation fails the strict build.
site_name: arm-control
site_description: Adaptive neural-network sliding mode control with input saturation, on MuJoCo arms
docs_dir: docs
site_dir: build/site
strict: true
# Pages reached by a link from another page rather than from the navigation.
not_in_nav: |
  results/bench_ray.md
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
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
  - The method: method.md
  - Results: results.md
  - Arms with n hinges: n-hinge.md
  - Your own arm file: your-arm.md
  - Gallery of the arms: gallery.md
  - The physical limit: limit.md
  - Plan, then track: plan.md
  - The command line: cli.md
  - The Gymnasium environment: gymnasium.md
  - Performance: performance.md
  - Troubleshooting: troubleshooting.md
  - Reliability:
      - Outputs, errors and interrupts: reliability.md
      - What is never lost: reliability-data.md
      - Signals, exits and messages: reliability-exits.md
      - No silent output, sizes, the environment: reliability-values.md
  - Development: development.md
