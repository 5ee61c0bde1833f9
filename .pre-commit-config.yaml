# pre-commit hooks (https://pre-commit.com): the checks of `make lint`, run with the tools of the project's .venv
# (tools/setup_env.sh installs them at the versions requirements.txt pins), so no hook needs the network or an
# environment of its own.  Set up with `make setup`, then `pre-commit install`; pre-commit itself is not a
# dependency of the project.
#
# `language: system` runs the entry as it is; pre-commit 4.4 also knows it as `unsupported` (and warns that
# `system` is deprecated), older versions know only `system`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check (ruff.toml)
        entry: .venv/bin/ruff check
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (mypy.ini)
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        # mypy.ini names the files and their levels; checking only the changed files would miss what they break.
        pass_filenames: false
