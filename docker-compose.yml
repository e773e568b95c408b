# modgait on one host: MongoDB, the task server (gunicorn) and scalable workers.
#
#   export MODGAIT_TOKEN=...                        # required: a long random secret
#   docker compose up -d mongo server               # the store and the API (+ dashboard)
#   docker compose up -d --scale worker=8 worker    # 8 worker containers on this host
#   docker compose run --rm taskmanager             # an example run (profile "manual")
#
# Workers on other machines need only the server's URL and the token (docs/deploy.md).
# Tested: tests/deploy/ checks that it parses, that every command is a real `modgait`
# command with real flags, and that ports, hosts and environment line up; .ci/run-deploy
# brings it up with podman-compose (all but mongo, docs/deploy.md "With podman").
name: modgait

x-logging: &logging
  # Rotate logs: a run left going over a weekend must not fill the disk.
  driver: json-file
  options:
    max-size: "20m"
    max-file: "5"

x-modgait: &modgait
  image: modgait:latest
  build:
    context: .
  logging: *logging
  # tini as PID 1: forwards SIGTERM to modgait (clean shutdown: a worker finishes or
  # abandons its trial, the server drains its requests) and reaps child processes.
  init: true

services:
  mongo:
    image: mongo:7.0
    restart: unless-stopped
    # No published port: only the server talks to MongoDB, over the compose network.
    volumes:
      - mongo-data:/data/db
    healthcheck:
      test: ["CMD", "mongosh", "--quiet", "--eval", "quit(db.adminCommand('ping').ok ? 0 : 1)"]
      interval: 10s
      timeout: 5s
      retries: 6
      start_period: 20s
    logging: *logging

  server:
    <<: *modgait
    command:
      - server
      - --host
      - 0.0.0.0
      - --port
      - "8642"
      - --store
      - mongodb://mongo:27017/modgait
      - --http-procs
      - "${MODGAIT_SERVER_HTTP_PROCS:-4}"
    environment:
      MODGAIT_TOKEN: ${MODGAIT_TOKEN:?MODGAIT_TOKEN must be set to a long random secret, see docs/deploy.md}
    ports:
      # Put a TLS reverse proxy in front for other machines (docs/deploy.md): then set
      # MODGAIT_PUBLISH=127.0.0.1:8642 so that only the proxy reaches the server.
      - "${MODGAIT_PUBLISH:-8642}:8642"
    volumes:
      - server-data:/data
    depends_on:
      mongo:
        condition: service_healthy
    restart: unless-stopped
    # gunicorn lets requests in flight finish for up to 10 s after SIGTERM (clients
    # repeat a long poll that was cut short); then compose may kill it.
    stop_grace_period: 15s
    healthcheck:
      # python:3.11-slim has no curl; /health needs no token and reports the store.
      # One shell line (CMD-SHELL): podman-compose 1.0.3 garbles the ["CMD", ...] form.
      test:
        - CMD-SHELL
        - >-
          python -c "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8642/api/v1/health', timeout=4).status == 200 else 1)"
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 15s

  worker:
    <<: *modgait
    # Scaled with `--scale worker=N`: no container_name and no published ports, so any
    # number of copies can run. Each container runs MODGAIT_WORKER_PROCS processes.
    command:
      - worker
      - --procs
      - "${MODGAIT_WORKER_PROCS:-1}"
    environment:
      MODGAIT_SERVER: http://server:8642
      MODGAIT_TOKEN: ${MODGAIT_TOKEN:?MODGAIT_TOKEN must be set to a long random secret, see docs/deploy.md}
    depends_on:
      server:
        condition: service_healthy
    restart: unless-stopped
    # On SIGTERM a worker finishes its current trials and exits; if this grace period
    # runs out first, their leases expire and other workers redo them: nothing is lost.
    stop_grace_period: 30s

  taskmanager:
    <<: *modgait
    # An example run, started by hand: `docker compose run --rm taskmanager`.
    # It must not restart by itself: a second `optimise` would create a second run.
    # If it dies, continue the same run with
    #   docker compose run --rm taskmanager resume RUN_ID
    profiles: ["manual"]
    command:
      - optimise
      - --robot
      - quadruped
      - --controller
      - cpg
      - --algorithm
      - ga
      - --budget
      - "2000"
      - --trials
      - "3"
      - --seed
      - "7"
      - --name
      - quad-cpg-ga
    environment:
      MODGAIT_SERVER: http://server:8642
      # `server` resolves only inside the compose network: the dashboard links it prints
      # use this URL instead (the published port on this host, or the TLS proxy's URL).
      MODGAIT_PUBLIC_URL: ${MODGAIT_PUBLIC_URL:-http://localhost:8642}
      MODGAIT_TOKEN: ${MODGAIT_TOKEN:?MODGAIT_TOKEN must be set to a long random secret, see docs/deploy.md}
    depends_on:
      server:
        condition: service_healthy
    restart: "no"

volumes:
  mongo-data:
  server-data:
