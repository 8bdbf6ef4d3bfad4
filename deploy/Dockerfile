# Attractor in a small runtime image: attractord, attractorctl, attractor_robot,
# attractor_controller and attractor-web (the browser console), built in Release on Debian 12,
# plus make-identities.sh (with openssl).
#
# Stages:
#   build     debian:12 + deploy/install-deps.sh (every package Attractor needs to build, test
#             and run: building here proves the list complete), then the four programs. It also
#             writes the Debian packages that ship the programs' shared libraries (ldd +
#             dpkg -S), so that the next stage installs exactly those.
#   app       debian:12 + those runtime packages and openssl (no compilers, no -dev packages,
#             no documentation), the programs, a non-root user, the /data volume and a health
#             check.
#   postgres  app + Debian's PostgreSQL server (the compose file's shared store; the server
#             brings LLVM for its JIT, ICU and Perl: about 300 MB, so it is an image of its
#             own, ATTRACTOR_IMAGE-postgres in the compose file; its layers below are app's).
#   runtime   app: the default target (the last stage).
#
# Build from the repository root (.dockerignore keeps build folders and local outputs out of
# the context); the base image debian:12 comes from Docker Hub or deploy/make-base-image.sh:
#   docker build -f deploy/Dockerfile -t attractor:latest .
#   docker build -f deploy/Dockerfile --target postgres -t attractor:latest-postgres .
# Run (DDS needs the host's network for the loopback configuration, see docker-compose.yml):
#   docker run --rm --network host -v attractor-data:/data attractor:latest
#
# Only plain Dockerfile instructions: Debian's docker-compose 1.29 builds through the classic
# builder (no BuildKit mounts or heredocs).

# ---- build -----------------------------------------------------------------------------------
FROM debian:12 AS build

ARG BUILD_TYPE=Release
ENV DEBIAN_FRONTEND=noninteractive

# Dependencies first, so that a source change does not re-run apt.
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh --no-browser && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh

# Only the sources the four programs need (no tests, build folders or datasets).
WORKDIR /src
COPY CMakeLists.txt ./
COPY idl idl
COPY dds dds
COPY core core
COPY server server
COPY client client
COPY web web

RUN cmake -S /src -B /tmp/build -G Ninja -DCMAKE_BUILD_TYPE=${BUILD_TYPE} \
      -DATTRACTOR_BUILD_TESTS=OFF -DATTRACTOR_BUILD_BENCHMARKS=OFF -DATTRACTOR_BUILD_PYTHON=OFF \
 && cmake --build /tmp/build -j "$(nproc)" \
      --target attractord attractorctl attractor_robot attractor_controller attractor-web \
 && mkdir -p /opt/attractor/bin \
 && install -s -m 0755 /tmp/build/server/attractord /tmp/build/client/attractorctl \
      /tmp/build/client/attractor_robot /tmp/build/client/attractor_controller \
      /tmp/build/web/attractor-web /opt/attractor/bin/ \
 && rm -rf /tmp/build

# The runtime packages: the Debian package of every shared library the programs load (ldd may
# name a library by its /lib or its /usr/lib path under merged /usr; dpkg knows one of them).
# A library that no package ships stops the build.
RUN set -e; \
    for lib in $(ldd /opt/attractor/bin/* | awk '$2 == "=>" && $3 ~ /^\// { print $3 }' | sort -u); do \
      real="$(readlink -f "$lib")"; pkg=""; \
      for path in "$lib" "/usr$lib" "${lib#/usr}" "$real" "/usr$real" "${real#/usr}"; do \
        pkg="$(dpkg -S "$path" 2>/dev/null | head -n 1 | cut -d: -f1 | cut -d, -f1)"; \
        [ -z "$pkg" ] || break; \
      done; \
      if [ -z "$pkg" ]; then echo "no Debian package ships $lib" >&2; exit 1; fi; \
      echo "$pkg"; \
    done | sort -u >/opt/attractor/runtime-packages; \
    echo "runtime packages:" $(cat /opt/attractor/runtime-packages)

# ---- app -------------------------------------------------------------------------------------
FROM debian:12 AS app

ENV DEBIAN_FRONTEND=noninteractive

# No documentation, manual pages or translations (the copyright files stay).
RUN printf '%s\n' 'path-exclude=/usr/share/doc/*' 'path-include=/usr/share/doc/*/copyright' \
      'path-exclude=/usr/share/man/*' 'path-exclude=/usr/share/info/*' \
      'path-exclude=/usr/share/locale/*' 'path-exclude=/usr/share/lintian/*' \
      >/etc/dpkg/dpkg.cfg.d/90attractor-slim

# Cached while the programs' libraries stay the same (COPY compares the list's content).
COPY --from=build /opt/attractor/runtime-packages /tmp/runtime-packages
RUN apt-get update \
 && apt-get install -y --no-install-recommends $(cat /tmp/runtime-packages) openssl \
 && apt-get clean && rm -rf /var/lib/apt/lists/* /var/cache/debconf/*-old /var/log/*.log \
      /tmp/runtime-packages

# An unprivileged user owns the data folders; a named volume mounted on one of them starts with
# this ownership.
RUN useradd --system --create-home --home-dir /home/attractor attractor \
 && mkdir -p /data /outbox /security && chown attractor:attractor /data /outbox /security

COPY deploy/security/make-identities.sh /usr/local/bin/make-identities.sh
COPY deploy/cyclonedds-loopback.xml deploy/attractord.yaml /etc/attractor/
COPY --from=build /opt/attractor/bin/ /usr/local/bin/
RUN chmod 0755 /usr/local/bin/make-identities.sh && chmod 0644 /etc/attractor/* \
 && attractord --help >/dev/null && attractorctl --help >/dev/null \
 && attractor_robot --help >/dev/null && attractor_controller --help >/dev/null \
 && attractor-web --help >/dev/null

USER attractor
WORKDIR /home/attractor

# Defaults for one host (the plain profile); the compose file runs each service secured, with
# an identity from the /security volume.
ENV CYCLONEDDS_URI=file:///etc/attractor/cyclonedds-loopback.xml
VOLUME ["/data"]

# Healthy = the daemon answers `attractorctl status` over DDS from inside its own container:
# on DDS domain $ATTRACTOR_DOMAIN (default: the configuration's), as the identity
# $ATTRACTOR_HEALTH_IDENTITY when set (a secured daemon's own identity may not send admin
# requests; the compose file gives a viewer's), else as $CYCLONEDDS_URI. With several daemons
# on one store, `status` is answered by the one that holds the store's "" lease: the check then
# says that the fleet answers through this container's DDS stack.
HEALTHCHECK --interval=10s --timeout=20s --start-period=60s --retries=3 \
  CMD ["sh", "-c", "exec attractorctl ${ATTRACTOR_HEALTH_IDENTITY:+--identity \"$ATTRACTOR_HEALTH_IDENTITY\"} ${ATTRACTOR_DOMAIN:+--domain \"$ATTRACTOR_DOMAIN\"} --timeout 10 status >/dev/null"]

CMD ["attractord", "--data-dir", "/data"]

# ---- postgres --------------------------------------------------------------------------------
FROM app AS postgres

USER root
# The package makes no cluster of its own: the compose file's postgres service makes /pgdata's
# (its cluster on a volume), as the server package's user.
RUN mkdir -p /etc/postgresql-common/createcluster.d \
 && echo 'create_main_cluster = false' >/etc/postgresql-common/createcluster.d/90attractor.conf \
 && apt-get update \
 && apt-get install -y --no-install-recommends postgresql \
 && apt-get clean && rm -rf /var/lib/apt/lists/* /var/cache/debconf/*-old /var/log/*.log \
 && mkdir -p -m 0700 /pgdata && chown postgres:postgres /pgdata
USER postgres
WORKDIR /pgdata
VOLUME ["/pgdata"]
# The compose file's service gives the command (initdb on first start, then postgres) and the
# health check (pg_isready on its port).
HEALTHCHECK NONE
CMD ["sh", "-c", "echo 'attractor postgres image: run it as deploy/docker-compose.yml does (service postgres)' >&2; exit 2"]

# ---- runtime (the default target) --------------------------------------------------------------
FROM app AS runtime
