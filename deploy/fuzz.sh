#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz: the CSV loader, the model loaders, the batch
# conversion) with clang, ASan and UBSan in their own build folder, and runs each for a bounded
# time over its corpus (tests/fuzz/corpus/<name>; new inputs go to a scratch folder, not into the
# repository). Exits non-zero when a target crashes or a sanitizer reports.
#   FUZZ_BUILD_DIR  build folder (default: build/fuzz)
#   FUZZ_SECONDS    seconds per target (default: 20)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${FUZZ_BUILD_DIR:-$root/build/fuzz}"
seconds="${FUZZ_SECONDS:-20}"
sanitizers="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined"

CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DATTRACTOR_WERROR=OFF -DATTRACTOR_BUILD_TESTS=OFF -DATTRACTOR_BUILD_BENCHMARKS=OFF \
  -DATTRACTOR_FUZZ=ON "-DCMAKE_C_FLAGS=$sanitizers" "-DCMAKE_CXX_FLAGS=$sanitizers" \
  "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined" > "$build.configure.log" 2>&1 || {
  cat "$build.configure.log" >&2
  exit 1
}
cmake --build "$build" --target csv_fuzz model_fuzz batch_fuzz

for name in csv model batch; do
  scratch="$(mktemp -d)"
  log="$build/${name}_fuzz.log"
  echo "fuzz.sh: ${name}_fuzz for ${seconds} s over tests/fuzz/corpus/$name"
  if ! "$build/tests/fuzz/${name}_fuzz" -max_total_time="$seconds" -max_len=4096 -timeout=10 \
    -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$build/${name}-" \
    "$scratch" "$root/tests/fuzz/corpus/$name" > "$log" 2>&1; then
    rm -rf "$scratch"
    tail -40 "$log" >&2
    echo "fuzz.sh: ${name}_fuzz found a problem (above; log $log, input $build/${name}-*)" >&2
    exit 1
  fi
  rm -rf "$scratch"
  grep -E "^(Done|stat::number_of_executed_units)" "$log" || true
done
echo "fuzz.sh: every target ran ${seconds} s without a finding"
