# The checks of .ci/run, before every commit: `pip install -e ".[dev]" && pre-commit install`.
# All hooks are local and run the tools of the active environment, so they are the versions the
# dev extra pins, and mypy sees the project's own dependencies (numpy, torch, gymnasium, ...).
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy
        # The whole configured tree ([tool.mypy] files): a change in one module can break its callers.
        entry: mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
