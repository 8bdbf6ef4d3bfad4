#!/usr/bin/env bash
# Makes the Debian 12 base image that deploy/Dockerfile starts from (default name debian:12),
# when the container engine does not have it yet, without Docker Hub:
#
#   make-base-image.sh [IMAGE]
#
#   1. reads the Debian mirror of bookworm from this machine's own apt sources
#      (/etc/apt/sources.list, /etc/apt/sources.list.d/*.list one-line entries and
#      /etc/apt/sources.list.d/*.sources deb822 stanzas): nothing about the mirror is kept in the
#      repository;
#   2. debootstrap --variant=minbase bookworm into a temporary folder from that mirror;
#   3. writes the machine's Debian entries (bookworm, bookworm-updates, bookworm-security) as the
#      image's /etc/apt/sources.list, so that apt-get inside the image reaches the same mirror;
#   4. imports the folder: tar -C DIR -c . | docker import - IMAGE.
#
# An image already present is kept (exit 0 at once): remove it (docker image rm debian:12) to
# make it again. On a host that reaches Docker Hub, `docker pull debian:12` does the same job.
# Needs root (debootstrap; `apt-get install debootstrap` when it is missing) and a running
# Docker daemon. Exit codes: 0 the image exists, 1 it could not be made (the reason on stderr).
set -euo pipefail

image="${1:-debian:12}"
suite="bookworm"

die() {
  echo "make-base-image.sh: $*" >&2
  exit 1
}

command -v docker >/dev/null || die "docker (the client) not found: apt-get install docker.io"
docker info >/dev/null 2>&1 || die "no Docker daemon answers (docker info failed): start dockerd"
if docker image inspect "$image" >/dev/null 2>&1; then
  echo "make-base-image.sh: $image already present"
  exit 0
fi
[ "$(id -u)" -eq 0 ] || die "must run as root (debootstrap) to make $image"

# The machine's apt entries as lines "TYPE URI SUITE COMPONENTS...", from both formats.
apt_entries() {
  local f
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [ -f "$f" ] || continue
    # One-line format: deb [options] URI SUITE COMPONENTS... (options dropped).
    sed -e 's/#.*//' -e 's/\[[^]]*\]//' "$f" | awk '$1 == "deb" && NF >= 3 {
      line = $1; for (i = 2; i <= NF; i++) line = line " " $i; print line }'
  done
  for f in /etc/apt/sources.list.d/*.sources; do
    [ -f "$f" ] || continue
    # deb822: stanzas separated by blank lines; Types, URIs, Suites, Components, Enabled.
    awk '
      function flush(   t, u, s, nt, nu, ns, i, j, k, tl, ul, sl) {
        if (types != "" && uris != "" && suites != "" && tolower(enabled) != "no") {
          nt = split(types, tl, " "); nu = split(uris, ul, " "); ns = split(suites, sl, " ")
          for (i = 1; i <= nt; i++) for (j = 1; j <= nu; j++) for (k = 1; k <= ns; k++)
            print tl[i], ul[j], sl[k], comps
        }
        types = uris = suites = comps = enabled = ""; last = ""
      }
      /^[ \t]*#/ { next }
      /^[ \t]*$/ { flush(); next }
      /^[ \t]/ { # a continuation line of the last field
        v = $0; sub(/^[ \t]+/, "", v)
        if (last == "types") types = types " " v; else if (last == "uris") uris = uris " " v
        else if (last == "suites") suites = suites " " v
        else if (last == "components") comps = comps " " v
        next
      }
      {
        key = tolower($0); sub(/:.*/, "", key); v = $0; sub(/^[^:]*:[ \t]*/, "", v)
        last = key
        if (key == "types") types = v; else if (key == "uris") uris = v
        else if (key == "suites") suites = v; else if (key == "components") comps = v
        else if (key == "enabled") enabled = v
      }
      END { flush() }' "$f" | awk '$1 == "deb"'
  done
}

entries="$(apt_entries | awk -v s="$suite" '$3 == s || $3 ~ "^" s "-"' | sort -u)"
mirror="$(printf '%s\n' "$entries" | awk -v s="$suite" '$3 == s { print $2; exit }')"
[ -n "$mirror" ] ||
  die "no 'deb URI $suite' entry in /etc/apt/sources.list or /etc/apt/sources.list.d/ (*.list, *.sources): which Debian mirror should debootstrap use?"

if ! command -v debootstrap >/dev/null; then
  echo "make-base-image.sh: installing debootstrap"
  DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install -y \
    --no-install-recommends debootstrap >/dev/null || die "apt-get install debootstrap failed"
fi

root="$(mktemp -d /tmp/attractor-base.XXXXXX)"
cleanup() {
  # debootstrap mounts /proc and /sys inside the target while it runs; never delete through them.
  local m
  for m in proc sys dev/pts dev; do
    if mountpoint -q "$root/$m" 2>/dev/null; then umount -l "$root/$m" 2>/dev/null || true; fi
  done
  rm -rf --one-file-system "$root"
}
trap cleanup EXIT

echo "make-base-image.sh: debootstrap --variant=minbase $suite from the machine's apt mirror"
start=$(date +%s)
if ! debootstrap --variant=minbase "$suite" "$root" "$mirror" >"$root.log" 2>&1; then
  tail -n 20 "$root.log" >&2
  rm -f "$root.log"
  die "debootstrap failed (log above)"
fi
rm -f "$root.log"

# apt inside the image: the machine's Debian entries of this suite (one-line format).
printf '%s\n' "$entries" | awk '{ line = $1 " " $2 " " $3; if (NF < 4) line = line " main";
  for (i = 4; i <= NF; i++) line = line " " $i; print line }' >"$root/etc/apt/sources.list"
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* "$root"/tmp/* \
  "$root"/var/log/*.log
# As the official image: no recommends pulled in, no documentation-cache triggers to wait for.
printf 'APT::Install-Recommends "false";\n' >"$root/etc/apt/apt.conf.d/90attractor-norecommends"

tar --numeric-owner -C "$root" -c . |
  docker import --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["bash"]' - "$image" >/dev/null || die "docker import failed"
echo "make-base-image.sh: made $image in $(($(date +%s) - start)) s" \
  "($(docker image inspect -f '{{.Size}}' "$image" | awk '{ printf "%.0f MB", $1 / 1e6 }'))"
