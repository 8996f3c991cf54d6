#!/usr/bin/env bash
# Installs bimanual with its test extras, then checks formatting and lints and runs the Rust and
# the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet ".[test]"
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --locked
python3 -m pytest -q
