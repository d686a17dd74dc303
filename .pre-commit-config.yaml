# The habits of `make lint`, run on every commit: `pre-commit install` once per checkout.
# The hooks use the project's own virtual environment (`make install`), so the versions are
# the ones pyproject.toml pins and nothing is downloaded.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: mypy
        name: mypy (strict)
        entry: .venv/bin/mypy symctl
        language: system
        types: [python]
        pass_filenames: false
      - id: import-linter
        name: import-linter (one-way layers)
        entry: .venv/bin/lint-imports
        language: system
        types: [python]
        pass_filenames: false
