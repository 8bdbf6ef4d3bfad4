# Attractor in one image: attractord, attractorctl, attractor_robot and attractor_controller,
# built in Release on Debian 12 from the Debian packages deploy/install-deps.sh installs.
#
# Build from the repository root (the compose file does this):
#   docker build -f deploy/Dockerfile -t attractor:latest .
# Run (DDS needs the host's network for the loopback configuration, see docker-compose.yml):
#   docker run --rm --network host -v attractor-data:/data attractor:latest
#
# Only plain Dockerfile instructions: Debian's docker-compose 1.29 builds through the classic
# builder (no BuildKit mounts or heredocs).
FROM debian:12

ARG BUILD_TYPE=Release
ENV DEBIAN_FRONTEND=noninteractive

# Dependencies first, so that a source change does not re-run apt.
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh

# Only the sources (no build folders, no datasets: they are mounted at run time).
WORKDIR /src
COPY CMakeLists.txt ./
COPY idl idl
COPY dds dds
COPY core core
COPY server server
COPY client client
COPY tests tests
COPY deploy deploy

RUN cmake -S /src -B /tmp/build -G Ninja -DCMAKE_BUILD_TYPE=${BUILD_TYPE} \
      -DATTRACTOR_BUILD_TESTS=OFF -DATTRACTOR_BUILD_BENCHMARKS=OFF \
 && cmake --build /tmp/build -j "$(nproc)" \
      --target attractord attractorctl attractor_robot attractor_controller \
 && install -m 0755 /tmp/build/server/attractord /tmp/build/client/attractorctl \
      /tmp/build/client/attractor_robot /tmp/build/client/attractor_controller /usr/local/bin/ \
 && install -m 0755 deploy/security/make-identities.sh /usr/local/bin/make-identities.sh \
 && install -D -m 0644 deploy/cyclonedds-loopback.xml /etc/attractor/cyclonedds-loopback.xml \
 && if [ -f deploy/attractord.yaml ]; then \
      install -D -m 0644 deploy/attractord.yaml /etc/attractor/attractord.yaml; fi \
 && rm -rf /tmp/build

# An unprivileged user owns the data folder; a named volume mounted on /data starts with this
# ownership. /pgdata is the compose file's PostgreSQL cluster (the server package's user).
RUN useradd --system --create-home --home-dir /home/attractor attractor \
 && mkdir -p /data /outbox /security && chown attractor:attractor /data /outbox /security \
 && mkdir -p -m 0700 /pgdata && chown postgres:postgres /pgdata
USER attractor
WORKDIR /home/attractor

# Defaults for one host (the plain profile); the compose file runs each service secured, with
# an identity from the /security volume.
ENV CYCLONEDDS_URI=file:///etc/attractor/cyclonedds-loopback.xml
VOLUME ["/data"]
CMD ["attractord", "--data-dir", "/data"]
