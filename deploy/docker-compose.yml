# Attractor with docker compose: two daemons sharing a PostgreSQL store (they divide the skills,
# and either takes the other's over when it dies), a simulated robot that streams a LASA motion,
# a controller that follows the learned model, and the CLI (profile "ctl"). The quickstart
# (deploy/quickstart.sh) runs one daemon on its embedded SQLite store instead.
#
#   docker-compose -f deploy/docker-compose.yml build
#   docker-compose -f deploy/docker-compose.yml up            # attractord, robot, controller
#   docker-compose -f deploy/docker-compose.yml run --rm ctl skills
#   docker-compose -f deploy/docker-compose.yml run --rm ctl watch angle --count 3
#   docker-compose -f deploy/docker-compose.yml run --rm -v "$PWD:/files" ctl \
#       export angle --out /files/angle.pb
#   docker-compose -f deploy/docker-compose.yml down          # keeps the volumes: store,
#                                                            # identities, robot's outbox
#
# Volumes: attractor-pg (the store: every version survives down/up), attractor-security (the
# identities), robot-outbox (batches not yet acknowledged, re-sent by the next robot run).
# The daemons restart when they fail (restart: unless-stopped); the robot and the controller
# start once attractord is healthy. deploy/compose-test.sh runs all of this for real (CI).
#
# Secured by default and required (DDS Security: authenticated, encrypted, access-controlled;
# ATTRACTOR_REQUIRE_SECURITY=1 in every service, so a missing or broken identity stops the
# program instead of running it open): the one-shot
# `identities` service makes an identity per service on first run, with
# deploy/security/make-identities.sh, into the attractor-security volume (mounted at /security in
# every container, so the paths in each identity's cyclonedds.xml hold everywhere):
#   attractord-a and attractord-b (daemons), compose-robot (robot of ATTRACTOR_SKILL),
#   compose-controller (controller of ATTRACTOR_SKILL), operator (the ctl service), healthcheck
#   (a read-only viewer: the daemons' health check, `attractorctl status` inside each daemon's
#   container, see deploy/Dockerfile; `docker ps` shows healthy once the fleet answers), web
#   (a read-only viewer: the web service, attractor-web).
# Every process uses the host's network (network_mode: host) and loopback only (multicast off,
# unicast peer 127.0.0.1), as deploy/cyclonedds-loopback.xml: the containers meet each other in
# one DDS domain, and so do host processes started with an identity from the volume. To grant
# another skill, remove the volume (docker-compose down -v also removes the store) or run
# make-identities.sh in it again (see README, Security).
#
# Settings (environment variables, or a .env file next to this one):
#   ATTRACTOR_IMAGE     image to build / run               (default attractor:latest; the
#                       postgres service runs ATTRACTOR_IMAGE-postgres, the same plus the server)
#   ATTRACTOR_DOMAIN    DDS domain id                      (default 0)
#   ATTRACTOR_DATASETS  folder holding lasa/*.csv, mounted read-only at /datasets
#                       (default ../../shared/datasets, relative to this folder)
#   ATTRACTOR_CSV       the robot's and controller's CSV under that folder (default lasa/Angle.csv)
#   ATTRACTOR_SKILL     skill name                          (default angle)
#   ATTRACTOR_BATCHES   the robot's batches of demo ids     (default "0,1,2;3,4;5,6")
#   ATTRACTOR_PG_PORT   the store's PostgreSQL port on 127.0.0.1 (default 5433)
#   ATTRACTOR_WEB_PORT  the web console's port on 127.0.0.1 (default 8080)
#   ATTRACTOR_PG_PASSWORD  its password (default attractor; set your own), given to the daemons
#                       as PGPASSWORD, never on a command line
#
# Kept to the keys Debian's docker-compose 1.29 knows (no top-level name/include, no develop).

x-attractor: &attractor
  image: ${ATTRACTOR_IMAGE:-attractor:latest}
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  network_mode: host

services:
  # Makes the identities once (kept in the volume; re-running with them present does nothing).
  # A volume of a release before per-robot ack and per-requester reply partitions (no
  # partitions-v2 marker) gets them made again: the old permissions no longer match.
  identities:
    <<: *attractor
    entrypoint:
      - sh
      - -c
    command:
      - >-
        { test -f /security/partitions-v2 && test -d /security/web; } ||
        { make-identities.sh /security --daemon attractord-a --daemon attractord-b
        --robot compose-robot:${ATTRACTOR_SKILL:-angle}
        --controller compose-controller:${ATTRACTOR_SKILL:-angle} --operator operator
        --viewer healthcheck --viewer web && touch /security/partitions-v2; }
    environment:
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
    volumes:
      - attractor-security:/security
    healthcheck:
      disable: true
    restart: "no"

  # The shared store: Debian's PostgreSQL server, its cluster in the attractor-pg volume,
  # listening on 127.0.0.1 only, password (SCRAM) authentication. Its image is ATTRACTOR_IMAGE
  # plus the server (deploy/Dockerfile, target postgres), tagged ATTRACTOR_IMAGE-postgres.
  postgres:
    <<: *attractor
    image: ${ATTRACTOR_IMAGE:-attractor:latest}-postgres
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: postgres
    user: postgres
    entrypoint:
      - sh
      - -c
    command:
      - >-
        bin=$$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1);
        if [ ! -f /pgdata/PG_VERSION ]; then
        printf '%s\n' "$$PGPASSWORD" > /tmp/pwfile &&
        $$bin/initdb -D /pgdata -U attractor -A scram-sha-256 --pwfile=/tmp/pwfile -E UTF8 &&
        rm -f /tmp/pwfile || exit 1; fi;
        exec $$bin/postgres -D /pgdata -c listen_addresses=127.0.0.1
        -p ${ATTRACTOR_PG_PORT:-5433} -k /tmp
    environment:
      PGPASSWORD: ${ATTRACTOR_PG_PASSWORD:-attractor}
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
    volumes:
      - attractor-pg:/pgdata
    healthcheck:
      test: ["CMD", "pg_isready", "-q", "-h", "127.0.0.1", "-p", "${ATTRACTOR_PG_PORT:-5433}",
             "-U", "attractor", "-d", "postgres"]
      interval: 2s
      timeout: 5s
      retries: 60
    restart: unless-stopped
    stop_signal: SIGINT
    stop_grace_period: 30s

  # Two daemons on the shared store: each skill is learned and published by one of them at a
  # time (leases in the store); when one dies, the other takes its skills within lease_s.
  attractord:
    <<: *attractor
    environment:
      CYCLONEDDS_URI: file:///security/attractord-a/cyclonedds.xml
      PGPASSWORD: ${ATTRACTOR_PG_PASSWORD:-attractor}
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
      ATTRACTOR_HEALTH_IDENTITY: /security/healthcheck
    command:
      - attractord
      - --store
      - postgresql://attractor@127.0.0.1:${ATTRACTOR_PG_PORT:-5433}/postgres
      - --daemon-id
      - attractord-a
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - attractor-security:/security:ro
    depends_on:
      identities:
        condition: service_completed_successfully
      postgres:
        condition: service_healthy
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 30s

  attractord-b:
    <<: *attractor
    environment:
      CYCLONEDDS_URI: file:///security/attractord-b/cyclonedds.xml
      PGPASSWORD: ${ATTRACTOR_PG_PASSWORD:-attractor}
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
      ATTRACTOR_HEALTH_IDENTITY: /security/healthcheck
    command:
      - attractord
      - --store
      - postgresql://attractor@127.0.0.1:${ATTRACTOR_PG_PORT:-5433}/postgres
      - --daemon-id
      - attractord-b
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - attractor-security:/security:ro
    depends_on:
      identities:
        condition: service_completed_successfully
      postgres:
        condition: service_healthy
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 30s

  robot:
    <<: *attractor
    environment:
      CYCLONEDDS_URI: file:///security/compose-robot/cyclonedds.xml
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
    command:
      - attractor_robot
      - --skill
      - "${ATTRACTOR_SKILL:-angle}"
      - --data
      - /datasets/${ATTRACTOR_CSV:-lasa/Angle.csv}
      - --batches
      - "${ATTRACTOR_BATCHES:-0,1,2;3,4;5,6}"
      - --robot
      - compose-robot
      - --outbox
      - /outbox
      - --timeout
      - "120"
      - --json
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - ${ATTRACTOR_DATASETS:-../../shared/datasets}:/datasets:ro
      - robot-outbox:/outbox
      - attractor-security:/security:ro
    depends_on:
      attractord:
        condition: service_healthy
    healthcheck:
      disable: true
    restart: "no"

  controller:
    <<: *attractor
    environment:
      CYCLONEDDS_URI: file:///security/compose-controller/cyclonedds.xml
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
    command:
      - attractor_controller
      - --skill
      - "${ATTRACTOR_SKILL:-angle}"
      - --data
      - /datasets/${ATTRACTOR_CSV:-lasa/Angle.csv}
      - --wait
      - "600"
      - --json
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - ${ATTRACTOR_DATASETS:-../../shared/datasets}:/datasets:ro
      - attractor-security:/security:ro
    depends_on:
      attractord:
        condition: service_healthy
    healthcheck:
      disable: true
    restart: "no"

  # The browser console, read-only (a viewer's identity): http://127.0.0.1:ATTRACTOR_WEB_PORT/
  # on the host (loopback only). For operator actions run attractor-web with the operator's
  # identity instead (it prints the access token; see README, Web console).
  web:
    <<: *attractor
    environment:
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
    command:
      - attractor-web
      - --listen
      - 127.0.0.1:${ATTRACTOR_WEB_PORT:-8080}
      - --identity
      - /security/web
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - attractor-security:/security:ro
    depends_on:
      identities:
        condition: service_completed_successfully
      attractord:
        condition: service_healthy
    healthcheck:
      disable: true
    restart: unless-stopped
    stop_signal: SIGTERM

  # The operator's CLI: `run --rm ctl VERB ...` (arguments replace the default `status`).
  ctl:
    <<: *attractor
    profiles:
      - ctl
    environment:
      CYCLONEDDS_URI: file:///security/operator/cyclonedds.xml
      ATTRACTOR_DOMAIN: "${ATTRACTOR_DOMAIN:-0}"
      ATTRACTOR_REQUIRE_SECURITY: "1"  # a missing or broken identity stops a program
    entrypoint:
      - attractorctl
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    command:
      - status
    volumes:
      - ${ATTRACTOR_DATASETS:-../../shared/datasets}:/datasets:ro
      - attractor-security:/security:ro
    healthcheck:
      disable: true

volumes:
  attractor-pg:
  robot-outbox:
  attractor-security:
