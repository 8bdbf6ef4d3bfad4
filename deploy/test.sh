#!/usr/bin/env bash
# Builds Attractor in Release with warnings as errors and runs every test with ctest.
# Installs the Debian dependencies first when any is missing, checks formatting (clang-format)
# and runs the .clang-tidy checks (ATTRACTOR_SKIP_TIDY=1 skips them for a quick local run).
# Exits non-zero on any failure.
#   BUILD_DIR   build folder (default: build/release)
#   JOBS        parallel build jobs (default: nproc)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$root/build/release}"
jobs="${JOBS:-$(nproc)}"

"$root/deploy/install-deps.sh"

if [ -z "${ATTRACTOR_DATASETS:-}" ] && [ -d "$root/../shared/datasets" ]; then
  export ATTRACTOR_DATASETS="$(cd "$root/../shared/datasets" && pwd)"
fi
echo "test.sh: datasets: ${ATTRACTOR_DATASETS:-<none: dataset tests will be skipped>}"
# install-deps.sh installed the PostgreSQL server: the store tests on it fail rather than skip.
export ATTRACTOR_REQUIRE_POSTGRES="${ATTRACTOR_REQUIRE_POSTGRES:-1}"

# Formatting is part of the build: every tracked C++ file must match .clang-format.
if git -C "$root" rev-parse --git-dir >/dev/null 2>&1; then
  mapfile -t sources < <(git -C "$root" ls-files '*.cpp' '*.hpp')
  if ! (cd "$root" && clang-format --dry-run --Werror "${sources[@]}"); then
    echo "test.sh: files above are not formatted; run: clang-format -i \$(git ls-files '*.cpp' '*.hpp')" >&2
    exit 1
  fi
  echo "test.sh: ${#sources[@]} C++ files formatted"
fi

cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DATTRACTOR_WERROR=ON
cmake --build "$build" -j "$jobs"

# The .clang-tidy checks on every library, program and example source (warnings are errors).
if [ "${ATTRACTOR_SKIP_TIDY:-0}" != 1 ]; then
  echo "test.sh: clang-tidy (.clang-tidy) on the core's libraries, dds, server, client, Python binding and web sources"
  run-clang-tidy -p "$build" -j "$jobs" -quiet \
    "$root/(core/(model|learning|plot|report|bag)|server|dds|client|python|web)/(src|ctl|app|examples)/.*\.cpp" > "$build/clang-tidy.log" 2>&1 || {
    sed 's/\x1b\[[0-9;]*m//g' "$build/clang-tidy.log" | grep -E "(warning|error):" | sort -u >&2
    echo "test.sh: clang-tidy found the problems above (full log: $build/clang-tidy.log)" >&2
    exit 1
  }
fi
cd "$build"
ctest --output-on-failure -j "$jobs" --timeout 1200

# The libFuzzer targets, bounded (deploy/fuzz.sh; ATTRACTOR_SKIP_FUZZ=1 skips them).
if [ "${ATTRACTOR_SKIP_FUZZ:-0}" != 1 ]; then
  "$root/deploy/fuzz.sh"
fi
