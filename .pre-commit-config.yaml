# The checks of .ci/run, before each commit: pip install -e ".[test,dev]" && pre-commit install
# They run the tools of the project's venv (language: system), at the versions requirements/*.txt pin,
# so a commit is checked exactly as CI checks it.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (the [tool.mypy] files)
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
      - id: import-linter
        name: import-linter (the layering contracts)
        entry: lint-imports
        language: system
        types: [python]
        pass_filenames: false
      - id: lock-in-sync
        name: the lock files name every pyproject pin
        entry: python -m pytest -q -p no:cacheprovider tests/test_repo.py
        language: system
        files: ^(pyproject\.toml|requirements/.*\.txt)$
        pass_filenames: false
