#!/usr/bin/env bash
# The main job, as far as it exists today: the offline pipeline on one LASA motion.
#   1. installs the Debian dependencies (when missing) and builds Attractor in Release;
#   2. clusters the training demos with the PC-GMM and prints the mixture;
#   3. learns a stable LPV-DS (PC-GMM + O3 through Ipopt), writes the model file;
#   4. evaluates it on held-out demos (RMSE, e_dot, DTWD, convergence);
#   5. updates it incrementally from a new batch (KL merge + O1/O3 with old components fixed);
#   6. plots it (streamlines, ellipses, demos, reproductions) to a PNG.
# The daemon (attractord), the simulated robot and the controller over DDS do not exist yet;
# when they do, this script will start them on loopback instead.
#   MOTION      LASA motion name (default: Angle)
#   OUT         output folder (default: build/quickstart)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$root/build/release}"
out="${OUT:-$root/build/quickstart}"
motion="${MOTION:-Angle}"
datasets="${ATTRACTOR_DATASETS:-$root/../shared/datasets}"
csv="$datasets/lasa/$motion.csv"

"$root/deploy/install-deps.sh"
if [ ! -f "$csv" ]; then
  echo "quickstart.sh: $csv not found; set ATTRACTOR_DATASETS to the folder holding lasa/" >&2
  exit 1
fi
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j "$(nproc)" --target attractorctl
ctl="$build/client/attractorctl"
mkdir -p "$out"

echo
echo "== 1. PC-GMM on $motion, demos 0-3, every 2nd sample"
"$ctl" cluster --data "$csv" --demos 0-3 --subsample 2 --seed 1

echo
echo "== 2. LPV-DS (PC-GMM + O3) -> $out/$motion.pb"
"$ctl" fit --data "$csv" --demos 0-3 --subsample 2 --variant o3 --seed 1 --out "$out/$motion.pb"

echo
echo "== 3. Evaluation on the held-out demos 4-6"
"$ctl" eval --model "$out/$motion.pb" --data "$csv" --demos 4-6

echo
echo "== 4. Incremental update with demos 4-5 (the new batch alone), then evaluation on demo 6"
"$ctl" update --model "$out/$motion.pb" --data "$csv" --demos 4,5 --subsample 2 --seed 1 \
  --out "$out/$motion-v2.pb"
"$ctl" eval --model "$out/$motion-v2.pb" --data "$csv" --demos 6

echo
echo "== 5. Plot -> $out/$motion.png"
"$ctl" plot --model "$out/$motion.pb" --data "$csv" --out "$out/$motion.png"
"$ctl" convert --in "$out/$motion.pb" --out "$out/$motion.json"

echo
echo "quickstart.sh: done. Learned a stable model of '$motion' offline; files in $out."
echo "Not there yet: the attractord daemon, DDS batches, the simulated robot and controller."
