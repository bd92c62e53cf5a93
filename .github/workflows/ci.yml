# The checks of every push and pull request: the linters, and the README's test command on Linux
# and Windows, then the `slow` tests it leaves out: on Linux those include the bundle test
# (tests/test_installer.py builds and runs the bundle when CI=true, which GitHub sets). .ci/run does
# the same on a bare Debian machine.
name: CI

on:
  push:
    branches: [main]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

concurrency:
  group: ci-${{ github.ref }}
  cancel-in-progress: true

env:
  QT_QPA_PLATFORM: offscreen
  UV_PYTHON: "3.11"

jobs:
  lint:
    runs-on: ubuntu-latest
    timeout-minutes: 15
    steps:
      - uses: actions/checkout@v4
      - uses: astral-sh/setup-uv@v6
      - run: uv sync --locked
      - run: uv run ruff check .
      - run: uv run ruff format --check .
      - name: Layers (import-linter contracts in pyproject.toml)
        run: uv run lint-imports
      - name: Workflows against GitHub's schema
        run: uv run check-jsonschema --builtin-schema vendor.github-workflows .github/workflows/*.yml

  test:
    name: test (${{ matrix.os }})
    strategy:
      fail-fast: false
      matrix:
        os: [ubuntu-latest, windows-latest]
    runs-on: ${{ matrix.os }}
    timeout-minutes: 90
    steps:
      - uses: actions/checkout@v4
      - name: System libraries for Qt offscreen and for the bundle
        if: runner.os == 'Linux'
        run: |
          sudo apt-get update -qq
          sudo apt-get install -y -qq --no-install-recommends libegl1 libgl1 libxkbcommon0 \
            libfontconfig1 libfreetype6 libx11-6 libx11-xcb1 libxcb-icccm4 libxcb-keysyms1 \
            libxcb-cursor0 libxcb-image0 libxcb-render-util0 libxkbcommon-x11-0 binutils fonts-dejavu-core
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: astral-sh/setup-uv@v6
      - run: uv sync --locked
      - name: Tests (the README's test command)
        run: uv run pytest
      - name: The slow tests (the bundle build and run on Linux, long validations)
        run: uv run pytest -m slow
