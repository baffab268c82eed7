# The documentation site: `mkdocs build --strict` (tests/docs/test_site.py runs it; CI too).
# Install with `pip install -e ".[docs]"`; preview with `mkdocs serve`.
site_name: cosplay
site_description: COS-PLAY text game environments, skill-augmented LLM agents and co-evolution training
docs_dir: docs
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
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Environments:
      - 2048: envs/2048.md
      - Candy Crush: envs/candy.md
      - Tetris: envs/tetris.md
      - Super Mario Bros: envs/mario.md
      - Avalon: envs/avalon.md
      - Diplomacy: envs/diplomacy.md
  - Add a game: add-a-game.md
  - Benchmark harness and CLI: harness.md
  - Run explorer: explorer.md
  - Skill bank: skills.md
  - LLM backends: llm.md
  - Decision agent: decision.md
  - Training: training.md
  - Scaling out: scale.md
  - Stable-Baselines3: sb3.md
  - Architecture: architecture.md
  - Reliability: reliability.md
  - API reference:
      - Game table and env core: api/envs.md
      - Harness: api/harness.md
      - Core: api/core.md
