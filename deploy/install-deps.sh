#!/usr/bin/env bash
# Installs every Debian 12 package Attractor needs to build, test and run.
# Idempotent; run as root (or through sudo). Retries while another dpkg holds the lock.
#   --no-browser   leave out headless Chromium and its driver (only attractor-web's browser
#                  tests use them; deploy/Dockerfile's build stage builds without tests)
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git ca-certificates clang-format clang-tidy
  clang libclang-rt-14-dev
  cyclonedds-dev cyclonedds-tools libddsc0debian libssl-dev openssl
  libeigen3-dev libhwy-dev
  coinor-libipopt-dev liblapack-dev libblas-dev
  libprotobuf-dev protobuf-compiler
  libspdlog-dev libfmt-dev
  libcli11-dev
  libsqlite3-dev sqlite3
  libpq-dev postgresql postgresql-client
  libyaml-cpp-dev
  libnanoflann-dev
  libcairo2-dev
  libtinyxml2-dev
  nlohmann-json3-dev
  python3 python3-jsonschema python3-dev pybind11-dev python3-numpy python3-pytest python3-matplotlib
  libcpp-httplib-dev chromium chromium-driver fonts-dejavu-core curl
  libzstd-dev liblz4-dev
  libgtest-dev libgmock-dev googletest
  libbenchmark-dev
  librapidcheck-dev
  docker-compose
)

BROWSER=(chromium chromium-driver)
if [ "${1:-}" = "--no-browser" ]; then
  kept=()
  for p in "${PACKAGES[@]}"; do
    case " ${BROWSER[*]} " in *" $p "*) ;; *) kept+=("$p") ;; esac
  done
  PACKAGES=("${kept[@]}")
fi

if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then exec sudo -E "$0" "$@"; fi
  echo "install-deps.sh: must run as root (apt-get)" >&2
  exit 1
fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps.sh: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi
echo "install-deps.sh: installing ${missing[*]}"

export DEBIAN_FRONTEND=noninteractive
retry() {
  local n=0
  until "$@"; do
    n=$((n + 1))
    if [ $n -ge 30 ]; then echo "install-deps.sh: giving up after $n tries: $*" >&2; return 1; fi
    echo "install-deps.sh: '$*' failed (dpkg lock or network); retry $n in 10 s" >&2
    sleep 10
  done
}
retry apt-get -o DPkg::Lock::Timeout=300 update
retry apt-get -o DPkg::Lock::Timeout=300 install -y --no-install-recommends "${missing[@]}"
