#!/usr/bin/env bash
# Installs bimanual with its test extras, then checks formatting and lints, runs the Rust and
# the Python tests, and builds the documentation site strictly.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet ".[test]"
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --locked
python3 -m pytest -q
# The documentation site: warnings (a broken link, a docstring that does not match its
# signature) fail. NO_MKDOCS_2_WARNING silences Material's notice about MkDocs 2.
NO_MKDOCS_2_WARNING=1 python3 -m mkdocs build --strict --quiet --site-dir "$(mktemp -d)"
