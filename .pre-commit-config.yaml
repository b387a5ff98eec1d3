# pre-commit install   # then every commit runs these on the changed files
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v6.0.0
    hooks:
      - id: end-of-file-fixer
        exclude: \.csv$
      - id: trailing-whitespace
        exclude: \.csv$
      - id: check-toml
      - id: check-merge-conflict
  - repo: local
    hooks:
      - id: fast-tests
        name: make test-fast
        entry: make test-fast
        language: system
        pass_filenames: false
        stages: [pre-push]
