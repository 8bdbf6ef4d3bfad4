#!/usr/bin/env bash
# The compose deployment, for real: builds the image and runs deploy/docker-compose.yml as a user
# does (secured, PostgreSQL store, two daemons, robot, controller, ctl), then checks from outside
# the containers what it promises. Run by .ci/run after deploy/test.sh; runs alone as well:
#
#   deploy/compose-test.sh
#
#   1. a container engine: `docker info` answers, or dockerd is started (as root; docker.io and
#      debootstrap are installed with apt-get when missing) and stopped again at the end;
#   2. the debian:12 base image: deploy/make-base-image.sh when the engine lacks it;
#   3. the image: docker build -f deploy/Dockerfile (the classic builder, as docker-compose
#      1.29 builds; cached layers keep a re-run short), its size printed;
#   4. docker-compose up -d, then: the daemons turn healthy (their health check), every
#      container runs ATTRACTOR_IMAGE, the robot exits 0 with every batch acknowledged
#      "accepted", the controller exits 0 with JSON saying it converged, every acknowledged
#      batch is learned into a stored version (`ctl versions` / `ctl show`: versions 1..N, all
#      ok, one active), the ctl service reaches the daemons on ATTRACTOR_DOMAIN, the web
#      service (a viewer's attractor-web) serves the skills page with the skill and refuses a pin;
#   5. a daemon killed with SIGKILL is restarted by the engine and turns healthy again;
#   6. docker-compose down, then up: every version is still there unchanged (the store's
#      volume), the identities are the same (their volume), the robot's new batches are
#      acknowledged and learned on top (versions N+1...), the controller converges again;
#   7. docker-compose down -v (always, also on failure); the images stay for the next run.
#
# Exit codes: 0 passed, or skipped where containers cannot run at all (no root to start dockerd,
# no cgroups, ...: one line "compose-test: SKIPPED: containers cannot run here: REASON");
# 1 a failure (build, start or an assertion; the services' logs are printed). Bounded: the whole
# run is killed after ATTRACTOR_COMPOSE_TEST_TIMEOUT_S (default 1800 s).
#
# Settings (environment): ATTRACTOR_DATASETS (default ../shared/datasets beside the repository;
# mounted read-only, never copied into the image), ATTRACTOR_IMAGE (default
# attractor:compose-test), ATTRACTOR_COMPOSE_TEST_DOMAIN (DDS domain, default 97),
# ATTRACTOR_COMPOSE_TEST_PG_PORT (default 54397), ATTRACTOR_COMPOSE_TEST_WEB_PORT (default
# 58097), ATTRACTOR_COMPOSE_TEST_PROJECT (compose
# project name, default attractor-compose-test), ATTRACTOR_COMPOSE_TEST_LOGS (folder for the
# logs, default a new temporary folder).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
deploy="$root/deploy"
budget="${ATTRACTOR_COMPOSE_TEST_TIMEOUT_S:-1800}"

# The hard bound: the script runs again under timeout(1), which signals its whole process group
# (dockerd, started in a session of its own, is stopped by the trap below).
if [ -z "${ATTRACTOR_COMPOSE_TEST_BOUNDED:-}" ]; then
  export ATTRACTOR_COMPOSE_TEST_BOUNDED=1
  rc=0
  timeout --kill-after=120 "$budget" "$0" "$@" || rc=$?
  if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
    echo "compose-test: FAILED: not done within ATTRACTOR_COMPOSE_TEST_TIMEOUT_S = $budget s" >&2
  fi
  exit "$rc"
fi

project="${ATTRACTOR_COMPOSE_TEST_PROJECT:-attractor-compose-test}"
export ATTRACTOR_IMAGE="${ATTRACTOR_IMAGE:-attractor:compose-test}"
export ATTRACTOR_DOMAIN="${ATTRACTOR_COMPOSE_TEST_DOMAIN:-97}"
export ATTRACTOR_PG_PORT="${ATTRACTOR_COMPOSE_TEST_PG_PORT:-54397}"
export ATTRACTOR_WEB_PORT="${ATTRACTOR_COMPOSE_TEST_WEB_PORT:-58097}"
export ATTRACTOR_SKILL=angle
export ATTRACTOR_CSV=lasa/Angle.csv
export ATTRACTOR_BATCHES="0,1,2;3,4;5,6"
batches=3
if [ -z "${ATTRACTOR_DATASETS:-}" ] && [ -d "$root/../shared/datasets" ]; then
  ATTRACTOR_DATASETS="$(cd "$root/../shared/datasets" && pwd)"
fi
export ATTRACTOR_DATASETS="${ATTRACTOR_DATASETS:-}"
logs="${ATTRACTOR_COMPOSE_TEST_LOGS:-$(mktemp -d /tmp/attractor-compose-test.XXXXXX)}"
mkdir -p "$logs"

t0=$(date +%s)
phase_start=$t0
timings=()
phase_done() {  # phase_done NAME: prints and records the seconds since the last phase ended
  local now
  now=$(date +%s)
  timings+=("$1 $((now - phase_start)) s")
  echo "compose-test: [$1] done in $((now - phase_start)) s"
  phase_start=$now
}
skip() {
  echo "compose-test: SKIPPED: containers cannot run here: $*"
  exit 0
}
started_dockerd=""
compose_up=""
fail() {
  echo "compose-test: FAILED: $*" >&2
  if [ -n "$compose_up" ]; then
    echo "compose-test: the services' last log lines:" >&2
    dc logs --no-color --tail 40 >&2 2>&1 || true
  fi
  echo "compose-test: logs in $logs" >&2
  exit 1
}

dc() { docker-compose -p "$project" -f "$deploy/docker-compose.yml" "$@"; }

cleanup() {
  local rc=$?
  trap - EXIT
  if [ -n "${context:-}" ] && [ "$context" != "$root" ]; then rm -rf "$context"; fi
  if [ -n "$compose_up" ]; then
    dc down -v --remove-orphans >>"$logs/compose.log" 2>&1 ||
      echo "compose-test: docker-compose down -v failed (see $logs/compose.log)" >&2
  fi
  if [ -n "$started_dockerd" ]; then
    kill -TERM "$started_dockerd" 2>/dev/null || true
    local deadline=$(($(date +%s) + 30))
    while kill -0 "$started_dockerd" 2>/dev/null && [ "$(date +%s)" -lt "$deadline" ]; do
      sleep 0.5
    done
    if kill -0 "$started_dockerd" 2>/dev/null; then
      echo "compose-test: dockerd did not stop within 30 s: killing it" >&2
      kill -KILL "$started_dockerd" 2>/dev/null || true
    fi
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 143' TERM
trap 'exit 130' INT

if [ -z "$ATTRACTOR_DATASETS" ] || [ ! -f "$ATTRACTOR_DATASETS/$ATTRACTOR_CSV" ]; then
  fail "no $ATTRACTOR_CSV under ATTRACTOR_DATASETS = \"$ATTRACTOR_DATASETS\" (set it to the folder holding lasa/)"
fi
command -v python3 >/dev/null || fail "python3 not found (deploy/install-deps.sh installs it)"
command -v docker-compose >/dev/null ||
  fail "docker-compose not found (deploy/install-deps.sh installs it)"

# ---- 1. a container engine ---------------------------------------------------------------------
wait_for_docker() {  # wait_for_docker SECONDS PID: until docker info answers or PID exits
  local deadline=$(($(date +%s) + $1))
  while [ "$(date +%s)" -lt "$deadline" ]; do
    docker info >/dev/null 2>&1 && return 0
    kill -0 "$2" 2>/dev/null || return 1
    sleep 0.5
  done
  return 1
}
if ! command -v docker >/dev/null || ! docker info >/dev/null 2>&1; then
  [ "$(id -u)" -eq 0 ] ||
    skip "no Docker daemon answers and starting one needs root (id -u = $(id -u))"
  if ! command -v dockerd >/dev/null || ! command -v debootstrap >/dev/null; then
    echo "compose-test: apt-get install docker.io debootstrap"
    DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install -y \
      --no-install-recommends docker.io debootstrap >"$logs/apt.log" 2>&1 ||
      skip "apt-get install docker.io debootstrap failed ($(tail -n 1 "$logs/apt.log"))"
  fi
  echo "compose-test: starting dockerd (log: $logs/dockerd.log)"
  setsid dockerd >"$logs/dockerd.log" 2>&1 &
  started_dockerd=$!
  if ! wait_for_docker 90 "$started_dockerd"; then
    reason="$(grep -E 'level=(fatal|error)|failed' "$logs/dockerd.log" | tail -n 1 | cut -c 1-300)"
    skip "dockerd did not come up within 90 s: ${reason:-see $logs/dockerd.log}"
  fi
fi
echo "compose-test: Docker $(docker version -f '{{.Server.Version}}' 2>/dev/null), $(docker-compose version --short 2>/dev/null || echo '?')"
phase_done engine

# ---- 2. the base image -------------------------------------------------------------------------
if ! docker image inspect debian:12 >/dev/null 2>&1; then
  [ "$(id -u)" -eq 0 ] || fail "debian:12 is missing and making it needs root (debootstrap)"
  "$deploy/make-base-image.sh" debian:12 || fail "deploy/make-base-image.sh could not make debian:12"
fi
# Can a container run at all (cgroups, namespaces, seccomp)? Not: the one line, and CI goes on.
if ! docker run --rm --network host debian:12 true >"$logs/probe.log" 2>&1; then
  skip "docker run debian:12 true failed: $(tail -n 1 "$logs/probe.log" | cut -c 1-300)"
fi
phase_done base-image

# ---- 3. the image ------------------------------------------------------------------------------
# Both images from one snapshot of the checkout (tracked and untracked files, not the ignored
# ones such as build folders), so that an edit during the build cannot make them differ.
context="$root"
if git -C "$root" rev-parse --git-dir >/dev/null 2>&1; then
  context="$logs/context"
  rm -rf "$context"
  mkdir -p "$context"
  (cd "$root" && git ls-files -z --cached --others --exclude-standard |
    tar -c --null -T - --ignore-failed-read 2>/dev/null) | tar -x -C "$context" ||
    fail "cannot copy the checkout to $context"
fi
echo "compose-test: docker build -f deploy/Dockerfile -t $ATTRACTOR_IMAGE (log: $logs/build.log)"
: >"$logs/build.log"
for target in runtime postgres; do
  tag="$ATTRACTOR_IMAGE"
  [ "$target" = runtime ] || tag="$ATTRACTOR_IMAGE-$target"
  if ! DOCKER_BUILDKIT=0 docker build -f "$context/deploy/Dockerfile" --target "$target" \
    -t "$tag" "$context" >>"$logs/build.log" 2>&1; then
    tail -n 40 "$logs/build.log" >&2
    fail "docker build --target $target failed (the lines above; the whole log: $logs/build.log)"
  fi
done
grep -E '^runtime packages:' "$logs/build.log" | tail -n 1 || true
cached=$(grep -c -- '---> Using cache' "$logs/build.log" || true)
size=$(docker image inspect -f '{{.Size}}' "$ATTRACTOR_IMAGE")
pg_size=$(docker image inspect -f '{{.Size}}' "$ATTRACTOR_IMAGE-postgres")
echo "compose-test: image $ATTRACTOR_IMAGE: $((size / 1000000)) MB, $ATTRACTOR_IMAGE-postgres: $((pg_size / 1000000)) MB ($cached build steps from the cache)"
docker image ls "${ATTRACTOR_IMAGE%%:*}"
[ "$context" = "$root" ] || rm -rf "$context"
phase_done image

# ---- helpers for the checks ----------------------------------------------------------------------
cid() {  # cid SERVICE: the id of the service's container (running or exited), "" if none
  docker ps -a -q --filter "label=com.docker.compose.project=$project" \
    --filter "label=com.docker.compose.service=$1" --filter "label=com.docker.compose.oneoff=False" |
    head -n 1
}
state() { docker inspect -f "$2" "$(cid "$1")" 2>/dev/null || echo "none"; }
wait_exited() {  # wait_exited SERVICE SECONDS: until its container has exited
  local deadline=$(($(date +%s) + $2))
  while [ "$(state "$1" '{{.State.Status}}')" != exited ]; do
    [ "$(date +%s)" -lt "$deadline" ] ||
      fail "$1 still $(state "$1" '{{.State.Status}}') after $2 s"
    sleep 1
  done
}
wait_healthy() {  # wait_healthy SERVICE SECONDS
  local deadline=$(($(date +%s) + $2)) h
  while :; do
    h="$(state "$1" '{{if .State.Health}}{{.State.Health.Status}}{{else}}no-healthcheck{{end}}')"
    [ "$h" = healthy ] && return 0
    [ "$(date +%s)" -lt "$deadline" ] || fail "$1 is $h, not healthy, after $2 s; its last health check: $(state "$1" '{{if .State.Health}}{{range .State.Health.Log}}{{.ExitCode}}: {{.Output}}{{end}}{{end}}' | tail -n 3)"
    sleep 1
  done
}
ctl() {  # ctl ARGS...: the ctl service (attractorctl --domain $ATTRACTOR_DOMAIN ARGS), stdout only
  dc run --rm -T ctl "$@" 2>>"$logs/ctl.log"
}

# The robot's acknowledgements: exit 0 and one "accepted" JSON line per batch. Writes the batch
# ids (epoch sequence) to FILE.
check_robot() {  # check_robot RUN FILE
  local id code
  wait_exited robot 900
  id="$(cid robot)"
  docker logs "$id" >"$logs/robot-$1.out" 2>"$logs/robot-$1.err"
  code="$(docker inspect -f '{{.State.ExitCode}}' "$id")"
  [ "$code" = 0 ] || fail "run $1: the robot exited $code: $(tail -n 3 "$logs/robot-$1.err")"
  python3 - "$logs/robot-$1.out" "$batches" "$2" <<'EOF' || fail "run $1: the robot's acknowledgements (above)"
import json, sys
lines = [l for l in open(sys.argv[1]) if l.strip()]
want = int(sys.argv[2])
acks = []
for l in lines:
    try:
        acks.append(json.loads(l))
    except ValueError:
        sys.exit(f"robot: not a JSON line: {l.strip()!r}")
bad = [a for a in acks if a.get("status") != "accepted" or a.get("skill") != "angle"
       or a.get("robot") != "compose-robot"]
if len(acks) != want or bad:
    sys.exit(f"robot: want {want} batches of angle from compose-robot acknowledged 'accepted', "
             f"got {len(acks)}: {acks}")
with open(sys.argv[3], "w") as f:
    for a in acks:
        f.write(f"{a['epoch']} {a['sequence']}\n")
print(f"compose-test: robot: {want} batches acknowledged accepted "
      f"({', '.join(str(a['epoch']) + '/' + str(a['sequence']) for a in acks)})")
EOF
}

check_controller() {  # check_controller RUN
  local id code
  wait_exited controller 900
  id="$(cid controller)"
  docker logs "$id" >"$logs/controller-$1.out" 2>"$logs/controller-$1.err"
  code="$(docker inspect -f '{{.State.ExitCode}}' "$id")"
  [ "$code" = 0 ] ||
    fail "run $1: the controller exited $code: $(tail -n 3 "$logs/controller-$1.err")"
  python3 - "$logs/controller-$1.out" <<'EOF' || fail "run $1: the controller's result (above)"
import json, sys
text = open(sys.argv[1]).read().strip()
try:
    r = json.loads(text.splitlines()[-1])
except (ValueError, IndexError):
    sys.exit(f"controller: no JSON result on stdout: {text!r}")
if r.get("converged") is not True or r.get("skill") != "angle" or int(r.get("version", 0)) < 1:
    sys.exit(f"controller: want converged on a version >= 1 of angle, got {r}")
print(f"compose-test: controller: converged on angle v{r['version']} "
      f"(final distance {r.get('final_distance')} < tolerance {r.get('tolerance')}, "
      f"{r.get('steps')} steps)")
EOF
}

# The web service (a viewer's console) serves the skills page with the skill on it, from the
# host (127.0.0.1:ATTRACTOR_WEB_PORT), and refuses an action.
check_web() {  # check_web RUN
  local deadline=$(($(date +%s) + 120)) url="http://127.0.0.1:$ATTRACTOR_WEB_PORT"
  until curl -fsS -o "$logs/web-$1.html" "$url/" 2>>"$logs/web.err" &&
    grep -q 'data-skill="angle"' "$logs/web-$1.html"; do
    [ "$(date +%s)" -lt "$deadline" ] ||
      fail "run $1: the web service's skills page at $url/ does not list angle within 120 s: $(tail -n 2 "$logs/web.err")"
    sleep 1
  done
  local code
  code="$(curl -s -o /dev/null -w '%{http_code}' -X POST -d version=1 "$url/skills/angle/pin")"
  [ "$code" = 403 ] || fail "run $1: the viewer's web console answered a pin with HTTP $code, not 403"
  echo "compose-test: web: the skills page at $url/ lists angle; a pin is refused (403, read-only)"
}

# Polls ctl until every batch in FILE is in some version's learned_batches; then checks the
# versions (1..N, all ok, exactly one active, at least MIN) and writes them to OUT (JSON lines).
check_learned() {  # check_learned RUN FILE MIN OUT
  local deadline=$(($(date +%s) + 600)) missing
  while :; do
    if ctl --json versions angle >"$logs/versions-$1.json" 2>/dev/null; then
      : >"$logs/learned-$1.json"
      local v
      for v in $(python3 -c 'import json,sys; [print(json.loads(l)["version"]) for l in open(sys.argv[1]) if l.strip()]' "$logs/versions-$1.json"); do
        ctl --json show angle --version "$v" >>"$logs/learned-$1.json" || true
      done
      missing="$(python3 - "$2" "$logs/learned-$1.json" <<'EOF'
import json, sys
want = {tuple(l.split()) for l in open(sys.argv[1]) if l.strip()}
have = set()
for l in open(sys.argv[2]):
    if l.strip():
        for b in json.loads(l).get("learned_batches", []):
            if b.get("robot") == "compose-robot":
                have.add((str(b["epoch"]), str(b["sequence"])))
print(len(want - have))
EOF
)"
      [ "$missing" = 0 ] && break
    else
      missing="? (ctl versions failed: $(tail -n 1 "$logs/ctl.log"))"
    fi
    [ "$(date +%s)" -lt "$deadline" ] ||
      fail "run $1: after 600 s, batches acknowledged but in no stored version: $missing"
    sleep 3
  done
  python3 - "$logs/versions-$1.json" "$3" "$4" <<'EOF' || fail "run $1: the stored versions (above)"
import json, sys
vs = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
n = len(vs)
if [v["version"] for v in vs] != list(range(1, n + 1)):
    sys.exit(f"versions: want 1..{n} without gaps, got {[v['version'] for v in vs]}")
if n < int(sys.argv[2]):
    sys.exit(f"versions: want at least {sys.argv[2]}, got {n}")
failed = [v for v in vs if v.get("status") != "ok"]
if failed:
    sys.exit(f"versions: some failed: {failed}")
active = [v["version"] for v in vs if v.get("active")]
if len(active) != 1:
    sys.exit(f"versions: want exactly one active, got {active}")
with open(sys.argv[3], "w") as f:  # what must never change: all but "active"
    for v in vs:
        f.write(json.dumps({k: x for k, x in v.items() if k != "active"}, sort_keys=True) + "\n")
print(f"compose-test: ctl versions: angle v1..v{n} stored, all ok, v{active[0]} active; "
      "every acknowledged batch learned")
EOF
}

check_images() {  # every container of the project runs ATTRACTOR_IMAGE (postgres: its -postgres)
  local c img want
  for c in $(docker ps -a -q --filter "label=com.docker.compose.project=$project"); do
    want="$ATTRACTOR_IMAGE"
    [ "$(docker inspect -f '{{index .Config.Labels "com.docker.compose.service"}}' "$c")" != postgres ] ||
      want="$ATTRACTOR_IMAGE-postgres"
    img="$(docker inspect -f '{{.Config.Image}}' "$c")"
    [ "$img" = "$want" ] ||
      fail "container $(docker inspect -f '{{.Name}}' "$c") runs $img, not $want (ATTRACTOR_IMAGE = $ATTRACTOR_IMAGE)"
  done
}

ca_sum() { dc run --rm -T --entrypoint sha256sum ctl /security/ca/identity_ca.pem 2>>"$logs/ctl.log" | cut -d' ' -f1; }

up() {  # up RUN
  echo "compose-test: docker-compose -p $project up -d (run $1; domain $ATTRACTOR_DOMAIN, PostgreSQL on 127.0.0.1:$ATTRACTOR_PG_PORT)"
  compose_up=1
  dc up -d --no-build >>"$logs/compose.log" 2>&1 ||
    fail "run $1: docker-compose up -d failed: $(tail -n 3 "$logs/compose.log")"
  wait_healthy attractord 240
  wait_healthy attractord-b 240
  echo "compose-test: attractord and attractord-b healthy"
  [ "$(state identities '{{.State.ExitCode}}')" = 0 ] || fail "run $1: the identities service failed"
}

# ---- 4. compose up -------------------------------------------------------------------------------
ATTRACTOR_PG_PASSWORD="ct-$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')"
export ATTRACTOR_PG_PASSWORD
compose_up=1
dc down -v --remove-orphans >>"$logs/compose.log" 2>&1 || true  # leftovers of an earlier run
up 1
check_images
check_robot 1 "$logs/batches-1.txt"
check_controller 1
check_learned 1 "$logs/batches-1.txt" 1 "$logs/kept-1.json"
check_web 1
n1=$(wc -l <"$logs/kept-1.json")
[ "$n1" -le "$batches" ] || fail "run 1: $n1 versions from $batches batches"
ca1="$(ca_sum)"
[ -n "$ca1" ] || fail "run 1: cannot read the identity CA from the attractor-security volume"
phase_done compose-up

# ---- 5. a daemon dies: the engine restarts it ------------------------------------------------------
pid="$(state attractord-b '{{.State.Pid}}')"
before="$(state attractord-b '{{.RestartCount}}')"
[ "$pid" -gt 0 ] 2>/dev/null || fail "attractord-b is not running (pid $pid)"
kill -KILL "$pid"
deadline=$(($(date +%s) + 120))
while [ "$(state attractord-b '{{.RestartCount}}')" -le "$before" ] ||
  [ "$(state attractord-b '{{.State.Running}}')" != true ]; do
  [ "$(date +%s)" -lt "$deadline" ] || fail "attractord-b killed (SIGKILL) but not restarted within 120 s"
  sleep 1
done
wait_healthy attractord-b 240
echo "compose-test: attractord-b killed with SIGKILL: restarted ($(state attractord-b '{{.RestartCount}}') restart) and healthy again"
phase_done restart

# ---- 6. down, up: everything kept ------------------------------------------------------------------
dc down >>"$logs/compose.log" 2>&1 || fail "docker-compose down failed: $(tail -n 3 "$logs/compose.log")"
up 2
check_images
check_robot 2 "$logs/batches-2.txt"
check_controller 2
check_learned 2 "$logs/batches-2.txt" $((n1 + 1)) "$logs/kept-2.json"
head -n "$n1" "$logs/kept-2.json" | diff "$logs/kept-1.json" - >"$logs/kept.diff" ||
  fail "after down/up, the versions of run 1 changed: $(cat "$logs/kept.diff")"
[ "$(ca_sum)" = "$ca1" ] || fail "after down/up, the identity CA changed (the attractor-security volume was not kept)"
echo "compose-test: after down/up: v1..v$n1 unchanged, $(($(wc -l <"$logs/kept-2.json") - n1)) new version(s) from the new batches, same identities"
phase_done down-up

# ---- 7. down -v ----------------------------------------------------------------------------------
dc down -v --remove-orphans >>"$logs/compose.log" 2>&1 || fail "docker-compose down -v failed"
compose_up=""
phase_done down
echo "compose-test: PASSED in $(($(date +%s) - t0)) s (${timings[*]/%/;}) image $ATTRACTOR_IMAGE $((size / 1000000)) MB, -postgres $((pg_size / 1000000)) MB"
