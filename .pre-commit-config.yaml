# The same static checks CI runs (scripts/check.sh, configured in pyproject.toml), as local
# hooks: they use the project's venv tools and fetch no hook repositories.
# Install once: .venv/bin/python -m pip install pre-commit && .venv/bin/pre-commit install
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check (pyproject.toml rules)
        entry: bash -c 'source scripts/env.sh && bash scripts/check.sh ruff'
        language: system
        types: [python]
        pass_filenames: false
      - id: mypy
        name: mypy (pyproject.toml gate)
        entry: bash -c 'source scripts/env.sh && bash scripts/check.sh mypy'
        language: system
        types: [python]
        pass_filenames: false
