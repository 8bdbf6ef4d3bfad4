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
# Every process uses the host's network (network_mode: host) and deploy/cyclonedds-loopback.xml
# (loopback only, multicast off, unicast peer 127.0.0.1), mounted in as CYCLONEDDS_URI: the
# containers meet each other, and processes started directly on the host, in one DDS domain.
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
  environment:
    CYCLONEDDS_URI: file:///etc/attractor/cyclonedds.xml

services:
  attractord:
    <<: *attractor
    command:
      - attractord
      - --data-dir
      - /data
      - --domain
      - "${ATTRACTOR_DOMAIN:-0}"
    volumes:
      - attractor-data:/data
      - ./cyclonedds-loopback.xml:/etc/attractor/cyclonedds.xml:ro
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 30s

  robot:
    <<: *attractor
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
      - ./cyclonedds-loopback.xml:/etc/attractor/cyclonedds.xml:ro
    depends_on:
      - attractord
    restart: "no"

  controller:
    <<: *attractor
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
      - ./cyclonedds-loopback.xml:/etc/attractor/cyclonedds.xml:ro
    depends_on:
      - attractord
    restart: "no"

  # The operator's CLI: `run --rm ctl VERB ...` (arguments replace the default `status`).
  ctl:
    <<: *attractor
    profiles:
      - ctl
    entrypoint:
      - attractorctl
    command:
      - status
    volumes:
      - ${ATTRACTOR_DATASETS:-../../shared/datasets}:/datasets:ro
      - ./cyclonedds-loopback.xml:/etc/attractor/cyclonedds.xml:ro

volumes:
  attractor-data:
  robot-outbox:
