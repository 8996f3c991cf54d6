#!/usr/bin/env bash
# Portable Linux wheels, built and checked on this machine:
#   1. an abi3 wheel for manylinux2014 (glibc 2.17) per target, cross-linked by zig (the
#      `ziglang` package; no Docker, no cross toolchain);
#   2. `auditwheel show` on each, which must report manylinux2014 compatibility;
#   3. the native wheel installed into a fresh venv whose PATH has no cargo or rustc, and the
#      README's main command run from outside the source tree.
#
#   bash scripts/build_wheels.sh [TARGET ...]     (default: x86_64 aarch64; wheels in dist/)
#
# Prints each wheel's size and the install time. Needs the Rust toolchain (rustup adds the
# aarch64 target if missing) and Python; installs maturin, ziglang and auditwheel into a
# private build venv.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(x86_64 aarch64)

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/build"
"$work/build/bin/pip" install --quiet "maturin>=1.16,<2.0" "ziglang>=0.13" "auditwheel>=6"

mkdir -p dist
for arch in "${targets[@]}"; do
  triple="$arch-unknown-linux-gnu"
  rustup target list --installed | grep -qx "$triple" || rustup target add "$triple"
  echo "== building $triple (manylinux2014)"
  # maturin finds zig as `python -m ziglang`: the build venv's python must come first.
  PATH="$work/build/bin:$PATH" maturin build --release --locked --zig --target "$triple" \
    --compatibility manylinux2014 --out "$work/wheels-$arch"
  wheel=$(ls "$work/wheels-$arch"/*.whl)
  "$work/build/bin/auditwheel" show "$wheel" | tee "$work/audit-$arch.txt"
  grep -q 'manylinux_2_17' "$work/audit-$arch.txt" || {
    echo "build_wheels: $wheel is not manylinux2014-compatible" >&2
    exit 1
  }
  cp "$wheel" dist/
  echo "$(basename "$wheel"): $(du -k "$wheel" | cut -f1) kB"
done

# Install the native wheel where no Rust is reachable, and run the README's main command.
native=$(uname -m)
wheel=$(ls dist/*manylinux*"$native"*.whl 2>/dev/null | head -1 || true)
if [ -z "$wheel" ]; then
  echo "build_wheels: no $native wheel built; skipping the install check"
  exit 0
fi
python3 -m venv "$work/user"
no_rust_path=$(echo "$PATH" | tr ':' '\n' | grep -v -e cargo -e rustup | paste -sd: -)
start=$(date +%s.%N)
env PATH="$work/user/bin:$no_rust_path" "$work/user/bin/pip" install --quiet --only-binary=:all: "$root/$wheel"
end=$(date +%s.%N)
echo "installed $(basename "$wheel") in $(python3 -c "print(f'{$end - $start:.1f}')") s (with numpy, from the index)"
(
  cd "$work"
  env PATH="$work/user/bin:$no_rust_path" sh -c '
    ! command -v cargo >/dev/null && ! command -v rustc >/dev/null || { echo "build_wheels: Rust on PATH" >&2; exit 1; }
    bimanual run paper-rmrc --no-progress
    python -c "import bimanual, sys; print(bimanual.__version__, bimanual.__file__); assert \"site-packages\" in bimanual.__file__"
  '
)
echo "build_wheels: ok"
