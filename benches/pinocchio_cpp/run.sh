#!/usr/bin/env bash
# Compile benches/pinocchio_cpp/bench.cpp against the pip-installed Pinocchio (`pin`, a cmeel
# wheel) and run it on the humanoid URDF. Downloads nothing.
#
#     bash benches/pinocchio_cpp/run.sh [calls_per_repeat] [repeats]
#
# Builds (each is compiled and run in turn; choose with BUILDS="lib-x86-64 inline-native" ...):
#   lib-x86-64     -march=x86-64, algorithms called from libpinocchio_default.so (the wheel's own
#                  generic x86-64 build: what a CMake user linking pinocchio::pinocchio gets)
#   inline-x86-64  -march=x86-64, algorithms instantiated from the headers in bench.cpp
#   inline-native  -march=native, algorithms instantiated from the headers in bench.cpp
#                  (AVX-512 here), Eigen's alignment and allocator pinned to the wheel's (below)
# There is no lib-native: the wheel's algorithms are compiled for generic x86-64 (SSE2) whatever
# we pass, so only this file's glue would change.
#
# Needs: python3 with `pin` installed, g++ (C++17), and two header-only packages that pin's wheel
# does not bring: Eigen 3 (pip `cmeel-eigen`, which installs into the same prefix, or Debian's
# libeigen3-dev) and urdfdom-headers (pip `cmeel-urdfdom-headers`, matching the version pin was
# built against, 3.0.0 for pin 4.1.0).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${PINBENCH_OUT:-${TMPDIR:-/tmp}/pinocchio_cpp_bench}"
builds="${BUILDS:-lib-x86-64 inline-x86-64 inline-native}"
python="${PYTHON:-python3}"

die() {
  echo "run.sh: $*" >&2
  exit 1
}

command -v "$python" >/dev/null || die "$python not found"
command -v g++ >/dev/null || die "g++ not found"

# Pinocchio's C++ prefix inside site-packages (cmeel wheels install to <purelib>/cmeel.prefix).
if [[ -n "${PIN_PREFIX:-}" ]]; then
  prefix="$PIN_PREFIX"
else
  "$python" -c "import pinocchio" 2>/dev/null \
    || die "Pinocchio is not installed for $python (pip install pin); nothing was built"
  prefix="$("$python" - <<'EOF'
import os, sysconfig
try:
    from cmeel.consts import CMEEL_PREFIX
except ImportError:
    CMEEL_PREFIX = "cmeel.prefix"
for base in (sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]):
    p = os.path.join(base, CMEEL_PREFIX)
    if os.path.isdir(p):
        print(p)
        break
EOF
)"
fi
[[ -n "$prefix" && -f "$prefix/include/pinocchio/config.hpp" ]] \
  || die "no Pinocchio C++ headers found (looked for <site-packages>/cmeel.prefix/include/pinocchio); is pin installed with pip?"
for lib in pinocchio_default pinocchio_parsers; do
  [[ -f "$prefix/lib/lib$lib.so" ]] || die "$prefix/lib/lib$lib.so not found"
done
pin_version="$(sed -n 's/^# *define PINOCCHIO_VERSION "\(.*\)"/\1/p' "$prefix/include/pinocchio/config.hpp")"

# Eigen 3 headers: the cmeel prefix first, then the system.
eigen=""
for d in "$prefix/include/eigen3" /usr/include/eigen3 /usr/local/include/eigen3; do
  if [[ -f "$d/Eigen/Core" ]]; then
    eigen="$d"
    break
  fi
done
[[ -n "$eigen" ]] \
  || die "Eigen 3 headers not found in $prefix/include/eigen3 or /usr/include/eigen3 (pin's wheel does not ship them): pip install cmeel-eigen, or apt-get install libeigen3-dev"
eigen_version="$(sed -n 's/^#define EIGEN_\(WORLD\|MAJOR\|MINOR\)_VERSION \([0-9]*\).*/\2/p' "$eigen/Eigen/src/Core/util/Macros.h" | paste -sd.)"

# urdfdom-headers (urdf_model/*.h), which pinocchio/parsers/urdf.hpp includes; pin's wheel does
# not ship them either.
urdfh=""
for d in "$prefix/include/urdfdom_headers" "$prefix/include" /usr/include /usr/local/include; do
  if [[ -f "$d/urdf_model/model.h" ]]; then
    urdfh="$d"
    break
  fi
done
[[ -n "$urdfh" ]] \
  || die "urdfdom headers (urdf_model/model.h) not found in $prefix/include/urdfdom_headers (pin's wheel does not ship them): pip install cmeel-urdfdom-headers"

# urdfdom-headers version macros, as the installed CMake target exports them.
targets="$prefix/lib/cmake/pinocchio/pinocchioTargets.cmake"
urdf_defs=()
for part in MAJOR MINOR PATCH; do
  v="$(grep -o "PINOCCHIO_URDFDOM_HEADERS_${part}_VERSION=[0-9]*" "$targets" 2>/dev/null | head -1 || true)"
  [[ -n "$v" ]] || die "cannot read PINOCCHIO_URDFDOM_HEADERS_${part}_VERSION from $targets"
  urdf_defs+=("-D$v")
done

URDF="${URDF:-$("$python" -c "import bimanual; print(bimanual.assets.path('robots/humanoid.urdf'))" 2>/dev/null || true)}"
[[ -n "$URDF" && -f "$URDF" ]] \
  || die "humanoid URDF not found: install bimanual in $python (maturin develop) or set URDF=path"

# The interface definitions of pinocchio::pinocchio_headers and pinocchio_parsers.
defs=(
  -DNDEBUG
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30
  -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12
  -DPINOCCHIO_WITH_URDFDOM "${urdf_defs[@]}"
)
incs=(-isystem "$prefix/include" -isystem "$eigen" -isystem "$urdfh")
libs=(-L"$prefix/lib" -Wl,-rpath,"$prefix/lib" -lpinocchio_parsers -lpinocchio_default)
export LD_LIBRARY_PATH="$prefix/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"

mkdir -p "$out"
echo "# pin $pin_version from $prefix; Eigen $eigen_version from $eigen; $(g++ --version | head -1)"
echo "# cpu: $(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1), $(nproc) cores; $(uptime | sed 's/.*load/load/')"
echo "# URDF: $URDF"

for b in $builds; do
  case "$b" in
    lib-x86-64) mode=(-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION) march=x86-64 ;;
    inline-x86-64) mode=() march=x86-64 ;;
    # Eigen's alignment and allocator must stay the wheel's (16 bytes, plain malloc): with
    # AVX/AVX-512 Eigen would otherwise align to 32/64 bytes and allocate with its own
    # offset-storing aligned malloc, so Eigen buffers allocated inside the wheel's libraries
    # (buildModel) and freed here, or the reverse, crash (plain -march=native segfaults in the
    # Model copy/destructor; pinning only EIGEN_MAX_ALIGN_BYTES still segfaults in free()).
    # -Wno-stringop-overread: GCC 12 warns about AVX-512 stores in JointComposite code, which
    # this model does not use.
    inline-native)
      mode=(-DEIGEN_MAX_ALIGN_BYTES=16 -DEIGEN_MAX_STATIC_ALIGN_BYTES=16
        -DEIGEN_MALLOC_ALREADY_ALIGNED=1 -Wno-stringop-overread)
      march=native
      ;;
    *) die "unknown build '$b' (lib-x86-64, inline-x86-64, inline-native)" ;;
  esac
  flags=(-std=c++17 -O3 "-march=$march" "${defs[@]}" "${mode[@]}")
  exe="$out/bench-$b"
  echo
  echo "## build $b: g++ ${flags[*]}"
  t0=$(date +%s)
  g++ "${flags[@]}" "${incs[@]}" "$here/bench.cpp" -o "$exe" "${libs[@]}" \
    || die "compiling bench.cpp ($b) failed"
  echo "# compiled in $(( $(date +%s) - t0 )) s"
  "$exe" "$URDF" "$@"
done
