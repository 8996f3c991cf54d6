# Wheels for every platform, tested installed, published on a tag with PyPI trusted publishing.
#
# Not run on the development machine (it has no hosted CI); written from `maturin generate-ci
# github` (maturin 1.16.0) and the maturin-action, setup-python and pypa/gh-action-pypi-publish
# documentation, then cut to what bimanual needs:
# - one abi3 wheel per platform (pyo3's abi3-py310), so no per-interpreter or free-threaded
#   builds (abi3 has no free-threaded ABI);
# - Linux: manylinux2014 (glibc 2.17) and musllinux_1_2, x86_64 and aarch64, each built on its
#   own architecture's runner;
# - the full test suite runs against the installed wheel where its oracles (Pinocchio, MuJoCo)
#   publish wheels: manylinux, macOS, Windows. musllinux runs a smoke test (they have no musl
#   wheels).
# scripts/build_wheels.sh builds and checks the manylinux2014 wheels on a development machine.
name: wheels

on:
  push:
    branches: [main]
    tags: ["v*"]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

jobs:
  linux:
    runs-on: ${{ matrix.runner }}
    strategy:
      fail-fast: false
      matrix:
        include:
          - { runner: ubuntu-24.04, target: x86_64, manylinux: "2014", tests: full }
          - { runner: ubuntu-24.04-arm, target: aarch64, manylinux: "2014", tests: full }
          - { runner: ubuntu-24.04, target: x86_64, manylinux: musllinux_1_2, tests: smoke }
          - { runner: ubuntu-24.04-arm, target: aarch64, manylinux: musllinux_1_2, tests: smoke }
    steps:
      - uses: actions/checkout@v6
      - uses: actions/setup-python@v6
        with:
          python-version: "3.12"
      - name: Build the wheel
        uses: PyO3/maturin-action@v1
        with:
          target: ${{ matrix.target }}
          manylinux: ${{ matrix.manylinux }}
          args: --release --locked --out dist
          sccache: ${{ !startsWith(github.ref, 'refs/tags/') }}
      - uses: actions/upload-artifact@v6
        with:
          name: wheels-linux-${{ matrix.target }}-${{ matrix.manylinux }}
          path: dist
      - name: Test the installed wheel
        if: ${{ matrix.tests == 'full' }}
        shell: bash
        run: |
          set -euo pipefail
          python -m venv /tmp/venv && source /tmp/venv/bin/activate
          pip install --no-index --no-deps --find-links dist bimanual
          pip install "$(ls dist/*.whl)[test]"
          python -m pytest -q
      - name: Smoke test (musl)
        if: ${{ matrix.tests == 'smoke' }}
        run: |
          docker run --rm -v "$PWD/dist:/dist" python:3.12-alpine sh -euc '
            pip install --no-index --find-links /dist bimanual --no-deps
            pip install numpy
            bimanual run paper-rmrc --no-progress
            bimanual run paper-rmrc --engine rapier --no-progress
          '

  macos:
    runs-on: ${{ matrix.runner }}
    strategy:
      fail-fast: false
      matrix:
        include:
          - { runner: macos-15-intel, target: x86_64 }
          - { runner: macos-latest, target: aarch64 }
    steps:
      - uses: actions/checkout@v6
      - uses: actions/setup-python@v6
        with:
          python-version: "3.12"
      - name: Build the wheel
        uses: PyO3/maturin-action@v1
        with:
          target: ${{ matrix.target }}
          args: --release --locked --out dist
          sccache: ${{ !startsWith(github.ref, 'refs/tags/') }}
      - uses: actions/upload-artifact@v6
        with:
          name: wheels-macos-${{ matrix.target }}
          path: dist
      - name: Test the installed wheel
        run: |
          set -euo pipefail
          python -m venv /tmp/venv && source /tmp/venv/bin/activate
          pip install "$(ls dist/*.whl)[test]"
          python -m pytest -q

  windows:
    runs-on: windows-latest
    steps:
      - uses: actions/checkout@v6
      - uses: actions/setup-python@v6
        with:
          python-version: "3.12"
          architecture: x64
      - name: Build the wheel
        uses: PyO3/maturin-action@v1
        with:
          target: x64
          args: --release --locked --out dist
          sccache: ${{ !startsWith(github.ref, 'refs/tags/') }}
      - uses: actions/upload-artifact@v6
        with:
          name: wheels-windows-x64
          path: dist
      - name: Test the installed wheel
        shell: bash
        run: |
          set -euo pipefail
          python -m venv venv && source venv/Scripts/activate
          pip install "$(ls dist/*.whl)[test]"
          python -m pytest -q

  sdist:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v6
      - uses: actions/setup-python@v6
        with:
          python-version: "3.12"
      - name: Build the sdist
        uses: PyO3/maturin-action@v1
        with:
          command: sdist
          args: --out dist
      - name: The sdist builds on its own
        run: |
          set -euo pipefail
          python -m venv /tmp/venv && source /tmp/venv/bin/activate
          pip install dist/*.tar.gz
          cd /tmp && bimanual run paper-rmrc --no-progress
      - uses: actions/upload-artifact@v6
        with:
          name: wheels-sdist
          path: dist

  publish:
    # Trusted publishing: no token; PyPI trusts this repository's `pypi` environment
    # (configure it once under the project's Publishing settings on pypi.org).
    if: ${{ startsWith(github.ref, 'refs/tags/v') }}
    needs: [linux, macos, windows, sdist]
    runs-on: ubuntu-latest
    environment: pypi
    permissions:
      id-token: write
    steps:
      - uses: actions/download-artifact@v7
        with:
          pattern: wheels-*
          path: dist
          merge-multiple: true
      - uses: pypa/gh-action-pypi-publish@release/v1
