#!/usr/bin/env bash
# The main job on one machine, over loopback DDS with an embedded store:
#   1. installs the Debian dependencies (when missing) and builds Attractor in Release;
#      makes the DDS Security identities on first run ($OUT/security, see
#      deploy/security/make-identities.sh): every process below runs secured, as its own role;
#   2. starts attractord (store under $OUT/data, DDS domain $DOMAIN, loopback only);
#   3. a controller subscribes to the skill and waits for its first model;
#   4. a simulated robot streams two batches of a LASA motion (demos 0-3, then 4-5) and waits for
#      each acknowledgement; the daemon learns version 1 (PC-GMM + O1) and version 2 (incremental);
#   5. the controller follows the model from the start of held-out demo 6 and reports convergence;
#   6. attractorctl shows the skill's versions, exports the active model and plots it; the
#      Python package fetches the same version and evaluates it on the held-out demo;
#   7. attractord is stopped with SIGTERM.
#   MOTION      LASA motion name (default: Angle)
#   OUT         output folder (default: build/quickstart)
#   DOMAIN      DDS domain id (default: 7)
#   BUILD_DIR   build folder (default: build/release)
#   SECURITY    "on" (default: authenticated, encrypted, access-controlled) or "off" (the plain
#               profile, deploy/cyclonedds-loopback.xml: local development only)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$root/build/release}"
out="${OUT:-$root/build/quickstart}"
motion="${MOTION:-Angle}"
domain="${DOMAIN:-7}"
datasets="${ATTRACTOR_DATASETS:-$root/../shared/datasets}"
csv="$datasets/lasa/$motion.csv"
skill="$(echo "$motion" | tr '[:upper:]' '[:lower:]')"

"$root/deploy/install-deps.sh"
if [ ! -f "$csv" ]; then
  echo "quickstart.sh: $csv not found; set ATTRACTOR_DATASETS to the folder holding lasa/" >&2
  exit 1
fi
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j "$(nproc)" --target attractord attractorctl attractor_robot \
  attractor_controller attractor_python attractor-web
# The interpreter the Python package was built for (Debian's python3).
python="$(sed -n 's/^Python3_EXECUTABLE:[A-Z]*=//p' "$build/CMakeCache.txt")"
python="${python:-/usr/bin/python3}"
daemon="$build/server/attractord"
ctl="$build/client/attractorctl"
robot="$build/client/attractor_robot"
controller="$build/client/attractor_controller"

export CYCLONEDDS_URI="file://$root/deploy/cyclonedds-loopback.xml"
rm -rf "$out/data"
mkdir -p "$out"

# Identities: one per process, made once (re-running keeps them; the robot and controller are
# granted this motion's skill).
security="${SECURITY:-on}"
as_daemon=() as_robot=() as_controller=() as_operator=()
if [ "$security" = "on" ]; then
  ids="$out/security"
  # (partitions-v2: made since acks and replies have a partition per robot and requester;
  # identities of an earlier release are made again.)
  if [ ! -f "$ids/quickstart-robot-$skill/cyclonedds.xml" ] || [ ! -f "$ids/partitions-v2" ]; then
    echo "== 0. DDS Security identities -> $ids"
    "$root/deploy/security/make-identities.sh" "$ids" --daemon attractord \
      --robot "quickstart-robot-$skill:$skill" --controller "quickstart-controller-$skill:$skill" \
      --operator operator >/dev/null
    touch "$ids/partitions-v2"
  fi
  as_daemon=(--identity "$ids/attractord")
  as_robot=(--identity "$ids/quickstart-robot-$skill")
  as_controller=(--identity "$ids/quickstart-controller-$skill")
  as_operator=(--identity "$ids/operator")
  # Every program below refuses to run open if its identity does not end up secured.
  export ATTRACTOR_REQUIRE_SECURITY=1
elif [ "$security" != "off" ]; then
  echo "quickstart.sh: SECURITY=\"$security\": must be on or off" >&2
  exit 2
fi

echo
echo "== 1. attractord on DDS domain $domain, store $out/data (log: $out/attractord.log)"
"$daemon" "${as_daemon[@]}" --data-dir "$out/data" --domain "$domain" >"$out/attractord.log" 2>&1 &
daemon_pid=$!
controller_pid=""
cleanup() {
  [ -n "$controller_pid" ] && kill "$controller_pid" 2>/dev/null || true
  kill -TERM "$daemon_pid" 2>/dev/null || true
  wait "$daemon_pid" 2>/dev/null || true
}
trap cleanup EXIT
# `status` waits (up to --timeout) for the daemon's reply: no sleeping here.
"$ctl" "${as_operator[@]}" --domain "$domain" --timeout 60 status

echo
echo "== 2. a controller waits for '$skill' version 2, then follows it from the start of demo 6"
"$controller" "${as_controller[@]}" --skill "$skill" --domain "$domain" --data "$csv" --demo 6 --min-version 2 \
  --wait 300 --json >"$out/controller.json" 2>"$out/controller.log" &
controller_pid=$!

echo
echo "== 3. a simulated robot streams two batches of '$motion': demos 0-3, then 4-5"
"$robot" "${as_robot[@]}" --skill "$skill" --data "$csv" --batches "0,1,2,3;4,5" --domain "$domain" --timeout 120

echo
echo "== 4. the controller's run (it waited for version 2)"
set +e
wait "$controller_pid"
controller_rc=$?
set -e
controller_pid=""
cat "$out/controller.json"
echo

echo
echo "== 5. the current version (watch), and every version"
"$ctl" "${as_operator[@]}" --domain "$domain" --timeout 300 watch "$skill" --count 1
"$ctl" "${as_operator[@]}" --domain "$domain" versions "$skill"

echo
echo "== 6. export the active model and plot it -> $out/$skill.png"
"$ctl" "${as_operator[@]}" --domain "$domain" show "$skill"
"$ctl" "${as_operator[@]}" --domain "$domain" export "$skill" --out "$out/$skill.pb"
"$ctl" eval --model "$out/$skill.pb" --data "$csv" --demos 6
"$ctl" plot --model "$out/$skill.pb" --data "$csv" --out "$out/$skill.png"
# The same model from Python (the package in $build/python): the daemon's active version, and
# its figures on the held-out demo.
PYTHONPATH="$build/python" "$python" - "$domain" "$skill" "$csv" "${as_operator[@]}" <<'PY'
import sys
import attractor
domain, skill, csv, *identity = sys.argv[1:]
client = attractor.Client(int(domain), identity[1] if identity else None, timeout=60)
model = client.model(skill)
m = model.metrics(attractor.load_demonstrations(csv, demos=[6]))
print(f"python: {model!r}; held-out demo 6: e_dot {m['e_dot']:.4f}, "
      f"converged {m['converged_fraction']:.0%} within {m['tolerance']:.3g}")
PY

echo
echo "== 7. the web console (attractor-web, the operator's identity) serves the skill's page"
web_flags=("${as_operator[@]}")
[ "$security" = "on" ] || web_flags=(--allow-plain)
"$build/web/attractor-web" --listen 127.0.0.1:0 --domain "$domain" "${web_flags[@]}" \
  --token-file "$out/web.token" >"$out/attractor-web.log" 2>&1 &
web_pid=$!
web_url=""
for _ in $(seq 1 300); do  # its first line names the port it took (up to 30 s)
  web_url="$(sed -n 's/.*listening on //p' "$out/attractor-web.log" | head -n 1)"
  [ -n "$web_url" ] || ! kill -0 "$web_pid" 2>/dev/null || { sleep 0.1; continue; }
  break
done
if [ -n "$web_url" ] && curl -fsS "$web_url/skills/$skill" | grep -q 'data-version="2"'; then
  echo "web: $web_url/skills/$skill lists $skill v2 (sign in with the token in $out/web.token)"
else
  echo "quickstart.sh: attractor-web did not serve $skill (log: $out/attractor-web.log)" >&2
  kill "$web_pid" 2>/dev/null || true
  exit 1
fi
kill -TERM "$web_pid" && wait "$web_pid" || true

echo
echo "== 8. stop attractord (SIGTERM)"
cleanup
trap - EXIT
if [ "$controller_rc" -ne 0 ]; then
  echo "quickstart.sh: the controller did not converge (exit $controller_rc); see $out" >&2
  exit 1
fi
echo "quickstart.sh: done. attractord learned '$skill' from the robot's batches, the controller"
echo "followed it to the attractor; files in $out."
