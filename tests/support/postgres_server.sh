#!/usr/bin/env bash
# A throw-away PostgreSQL server for the tests: `postgres_server.sh start DIR` makes a cluster in
# DIR (initdb), starts it listening on a Unix socket in DIR only (no TCP port, so runs never
# collide) and prints its URI; `postgres_server.sh stop DIR` stops it and removes DIR. As root (CI
# runs the tests as root, and the server refuses to run as root) the server runs as the
# `postgres` system user, or `nobody` when there is none. Exit 77 when this machine has no
# PostgreSQL server (the `postgresql` package; deploy/install-deps.sh installs it).
set -euo pipefail

usage() { echo "usage: $0 start|stop|uri DIR" >&2; exit 2; }
[ $# -eq 2 ] || usage
command=$1
dir=$2

bindir=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1 || true)
if [ -z "$bindir" ] || [ ! -x "$bindir/initdb" ]; then
  echo "postgres_server.sh: no PostgreSQL server on this machine (/usr/lib/postgresql/*/bin/initdb;" \
       "the postgresql package)" >&2
  exit 77
fi

run_as=""
if [ "$(id -u)" -eq 0 ]; then
  if id postgres >/dev/null 2>&1; then run_as=postgres; else run_as=nobody; fi
fi
as_server() {
  if [ -n "$run_as" ]; then runuser -u "$run_as" -- "$@"; else "$@"; fi
}

uri() { echo "postgresql://attractor@/postgres?host=$dir&port=5432"; }

case "$command" in
  start)
    if [ -f "$dir/data/postmaster.pid" ] && as_server "$bindir/pg_ctl" -D "$dir/data" status >/dev/null 2>&1; then
      uri
      exit 0
    fi
    rm -rf "$dir"
    mkdir -p "$dir"
    chmod 0700 "$dir"
    [ -z "$run_as" ] || chown "$run_as" "$dir"
    # trust, on a Unix socket only: a server for tests, reached by whoever may enter DIR.
    as_server "$bindir/initdb" -D "$dir/data" -U attractor -A trust -E UTF8 --no-sync \
      >"$dir/initdb.log" 2>&1 || { cat "$dir/initdb.log" >&2; exit 1; }
    as_server "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
      -o "-c listen_addresses='' -k $dir -p 5432 -c max_connections=300 -c shared_buffers=32MB" \
      start >/dev/null || { cat "$dir/server.log" >&2; exit 1; }
    chmod 0711 "$dir"  # the tests (and daemons) reach the socket through the folder
    uri
    ;;
  stop)
    if [ -d "$dir/data" ]; then
      as_server "$bindir/pg_ctl" -D "$dir/data" -m fast -w -t 60 stop >/dev/null 2>&1 || true
    fi
    rm -rf "$dir"
    ;;
  uri)
    uri
    ;;
  *)
    usage
    ;;
esac
