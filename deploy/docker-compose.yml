# Attractor on one host with docker compose: the daemon, a simulated robot that streams a LASA
# motion to it, a controller that follows the learned model, and the CLI (profile "ctl").
#
#   docker-compose -f deploy/docker-compose.yml build
#   docker-compose -f deploy/docker-compose.yml up            # attractord, robot, controller
#   docker-compose -f deploy/docker-compose.yml run --rm ctl skills
#   docker-compose -f deploy/docker-compose.yml run --rm ctl watch angle --count 3
#   docker-compose -f deploy/docker-compose.yml run --rm -v "$PWD:/files" ctl \
#       export angle --out /files/angle.pb
#   docker-compose -f deploy/docker-compose.yml down          # keeps the data volume
#
# Secured by default (DDS Security: authenticated, encrypted, access-controlled): the one-shot
# `identities` service makes an identity per service on first run, with
# deploy/security/make-identities.sh, into the attractor-security volume (mounted at /security in
# every container, so the paths in each identity's cyclonedds.xml hold everywhere):
#   attractord (daemon), compose-robot (robot of ATTRACTOR_SKILL),
#   compose-controller (controller of ATTRACTOR_SKILL), operator (the ctl service).
# Every process uses the host's network (network_mode: host) and loopback only (multicast off,
# unicast peer 127.0.0.1), as deploy/cyclonedds-loopback.xml: the containers meet each other in
# one DDS domain, and so do host processes started with an identity from the volume. To grant
# another skill, remove the volume (docker-compose down -v also removes the store) or run
# make-identities.sh in it again (see README, Security).
#
# Settings (environment variables, or a .env file next to this one):
#   ATTRACTOR_IMAGE     image to build / run               (default attractor:latest)
#   ATTRACTOR_DOMAIN    DDS domain id                      (default 0)
#   ATTRACTOR_DATASETS  folder holding lasa/*.csv, mounted read-only at /datasets
#                       (default ../../shared/datasets, relative to this folder)
#   ATTRACTOR_CSV       the robot's and controller's CSV under that folder (default lasa/Angle.csv)
#   ATTRACTOR_SKILL     skill name                          (default angle)
#   ATTRACTOR_BATCHES   the robot's batches of demo ids     (default "0,1,2;3,4;5,6")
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
  identities:
    <<: *attractor
    entrypoint:
      - sh
      - -c
    command:
      - >-
        test -f /security/operator/cyclonedds.xml ||
        make-identities.sh /security --daemon attractord
        --robot compose-robot:${ATTRACTOR_SKILL:-angle}
        --controller compose-controller:${ATTRACTOR_SKILL:-angle} --operator operator
    volumes:
      - attractor-security:/security
    restart: "no"

  attractord:
    <<: *attractor
    environment:
      CYCLONEDDS_URI: file:///security/attractord/cyclonedds.xml
    command:
      - attractord
      - --data-dir
      - /data
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - attractor-data:/data
      - attractor-security:/security:ro
    depends_on:
      identities:
        condition: service_completed_successfully
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 30s

  robot:
    <<: *attractor
    environment:
      CYCLONEDDS_URI: file:///security/compose-robot/cyclonedds.xml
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
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - ${ATTRACTOR_DATASETS:-../../shared/datasets}:/datasets:ro
      - robot-outbox:/outbox
      - attractor-security:/security:ro
    depends_on:
      - attractord
    restart: "no"

  controller:
    <<: *attractor
    environment:
      CYCLONEDDS_URI: file:///security/compose-controller/cyclonedds.xml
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
      - attractord
    restart: "no"

  # The operator's CLI: `run --rm ctl VERB ...` (arguments replace the default `status`).
  ctl:
    <<: *attractor
    profiles:
      - ctl
    environment:
      CYCLONEDDS_URI: file:///security/operator/cyclonedds.xml
    entrypoint:
      - attractorctl
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    command:
      - status
    volumes:
      - ${ATTRACTOR_DATASETS:-../../shared/datasets}:/datasets:ro
      - attractor-security:/security:ro

volumes:
  attractor-data:
  robot-outbox:
  attractor-security:
