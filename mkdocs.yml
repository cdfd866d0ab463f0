# The user documentation: `make docs` builds it (mkdocs build --strict, into site/);
# tests/test_docs.py runs the same strict build, so a broken link or a warning fails `make test`.
site_name: smsl
site_description: Multi-skill legged locomotion from joint-position-only expert clips (SMSL)
docs_dir: docs
site_dir: site
strict: true
# Only Markdown pages and the figures they show belong to the site.
exclude_docs: |
  gen_pages.py
  api/modules.toml

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  # getting-started.md includes the README's tour (one copy, the one the tour test runs).
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen_pages.py
  - literate-nav
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Project layout: project-layout.md
  - Guides:
      - Using the command-line tools: cli.md
      - Physics on a GPU (MJX): gpu.md
      - Processes, GPUs, machines, Slurm: distributed.md
  - Clips:
      - The clip format: clips.md
      - The shipped motions: motions.md
  - Dataset tools:
      - Robot logs: dataset/robot-logs.md
      - Video keypoints: dataset/video.md
      - Motion capture and retargeting: dataset/retargeting.md
      - Keyframes: dataset/keyframes.md
      - "Inputs from other labs: boards, camera health, fast motion capture, per-link TF": dataset/real-inputs.md
  - Training:
      - The training environment: training-env.md
      - The trainer: trainer.md
      - Evaluation: evaluation.md
      - Decisions on the paper's ambiguities: decisions.md
      - The Cassi baseline: cassi.md
  - Robot:
      - Robots: robots.md
      - The hardware bridge: hardware-bridge.md
      - "Deployment: runtime, safety, simulated robot": deploy.md
  - CLI verbs: verbs/
  - API reference: api/
  - Experiment record:
      - experiments/index.md
      - The paper's rules: experiments/paper-rules.md
      - The bipedal stance (A-E): experiments/biped-stance.md
      - Contact grace (F, H): experiments/contact-grace.md
      - Grace penalty (K): experiments/grace-penalty.md
      - Preset seeds (L): experiments/preset-seeds.md
      - Style weight (I, J, M, N, Q): experiments/style-weight.md
      - Gait ramp, epochs (P, R): experiments/gait-ramp-and-epochs.md
      - ReLU (T): experiments/relu.md
      - The shipped policy (U): experiments/shipped-policy.md
      - Gait quality: experiments/gait-quality.md
      - PPO precision, bf16 or float32: experiments/precision.md
      - Cassi and STA (X, Y, Z): experiments/cassi-sta.md
      - Entropy coefficient: experiments/entropy.md
      - The demo run: experiments/demo-runs.md
  - Benchmarks: benchmarks.md
  - Changelog: changelog.md
