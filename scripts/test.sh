#!/usr/bin/env bash
# The README's test command. It tests the package the way users get it:
#   1. `maturin sdist`, and a check that the sdist carries what a build needs;
#   2. that sdist built by pip (maturin's PEP 517 backend, Cargo.lock respected) into the
#      portable abi3 wheel, manylinux2014 (glibc 2.17) through zig, checked by auditwheel;
#   3. the wheel installed into a fresh venv with no Rust on PATH, imported and the README's
#      main command run there, outside the source tree;
#   4. the same wheel installed with its test extras into this environment;
# then checks formatting, lints and rustdoc, runs the Rust and the Python tests, and builds
# the documentation site strictly.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
# Every build here is built once: incremental caches would only add gigabytes to the disk.
export CARGO_INCREMENTAL=0
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Build tools in a private venv; maturin from the same requirement as [build-system].
maturin_req=$(python3 -c 'import tomllib; print(tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"][0])')
python3 -m venv "$work/tools"
"$work/tools/bin/pip" install --quiet "$maturin_req" "ziglang>=0.13" "auditwheel>=6"

# 1. The sdist.
"$work/tools/bin/maturin" sdist --out "$work/sdist" > /dev/null
sdist=$(ls "$work"/sdist/*.tar.gz)
tar tzf "$sdist" > "$work/sdist.txt"
for needed in Cargo.lock pyproject.toml assets/robots/humanoid.urdf assets/scenarios/paper-rmac.toml \
  python/bimanual/_core.pyi python/bimanual/py.typed third_party/rapier3d-f64/Cargo.toml \
  third_party/mcap/Cargo.toml; do
  grep -q "/$needed\$" "$work/sdist.txt" || { echo "test.sh: $needed is not in the sdist" >&2; exit 1; }
done
echo "sdist: $(basename "$sdist"), $(du -k "$sdist" | cut -f1) kB"

# 2. The wheel, built from the sdist by pip. No build isolation, so that maturin finds zig
#    (`python -m ziglang`) in the tools venv; --locked makes a stale Cargo.lock an error.
PATH="$work/tools/bin:$PATH" MATURIN_PEP517_ARGS="--locked --zig --compatibility manylinux2014" \
  "$work/tools/bin/pip" wheel --quiet --no-deps --no-build-isolation --wheel-dir "$work/wheel" "$sdist"
wheel=$(ls "$work"/wheel/*.whl)
"$work/tools/bin/auditwheel" show "$wheel" > "$work/audit.txt"
grep -q 'manylinux_2_17' "$work/audit.txt" || {
  cat "$work/audit.txt" >&2
  echo "test.sh: $(basename "$wheel") is not manylinux2014-compatible" >&2
  exit 1
}
echo "wheel: $(basename "$wheel"), $(du -k "$wheel" | cut -f1) kB"

# 3. Installed where no Rust is reachable, used from outside the source tree.
python3 -m venv "$work/user"
no_rust_path=$(echo "$PATH" | tr ':' '\n' | grep -v -e cargo -e rustup | paste -sd: -)
(
  cd "$work"
  env PATH="$work/user/bin:$no_rust_path" sh -ec '
    if command -v cargo > /dev/null || command -v rustc > /dev/null; then
      echo "test.sh: Rust is on the no-Rust PATH" >&2; exit 1
    fi
    pip install --quiet --only-binary=:all: "$1"
    python -c "import bimanual; assert \"site-packages\" in bimanual.__file__, bimanual.__file__"
    bimanual run paper-rmrc --level velocity --no-progress > /dev/null
  ' sh "$wheel"
)
echo "wheel: installed and ran in a venv without Rust"

# 4. The tests run against that wheel.
python3 -m pip install --quiet --force-reinstall --no-deps "$wheel"
python3 -m pip install --quiet "$wheel[test]"

cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked --quiet
cargo test --locked
# The per-step allocation check, on the release build users get (it is ignored in debug).
cargo test --release --locked -p bimanual-sim --test no_allocation
# The vendored mcap crate's own tests, where its patches' tests are (third_party/PATCHES.md),
# with its committed lock; release, as zstd's C code unoptimised takes minutes over their
# multi-MiB chunks. Its attachment, message and metadata tests read files of the mcap
# repository that the published crate does not ship, so they are not run.
# (Its build goes under the workspace's target directory: a target/ inside third_party/ would
# land in the next sdist.)
cargo test --release --locked --manifest-path third_party/mcap/Cargo.toml \
  --target-dir "${CARGO_TARGET_DIR:-$root/target}/vendored-mcap" --lib \
  --test chunks --test common --test compression --test damaged_chunks --test failed_reservation --test flush \
  --test handles_time0_messages --test round_trip
(cd "$root" && python3 -m pytest -q)
# The documentation site: warnings (a broken link, a docstring that does not match its
# signature) fail. NO_MKDOCS_2_WARNING silences Material's notice about MkDocs 2.
NO_MKDOCS_2_WARNING=1 python3 -m mkdocs build --strict --quiet --site-dir "$work/site"
