# culdesac on one PostgreSQL: one API process and two worker processes.
# A faithful mirror of the commands docs/SCALING.md gives and that
# tests/api/processes.rs and tests/netns/run.sh (PostgreSQL, the API and
# two workers on four hosts) run (`keys create`, `serve --workers 0`,
# `worker --health-listen`); it cannot be run in this project's CI (no
# Docker there).
#
#   docker compose -f deploy/compose.yaml up --build
#   docker compose -f deploy/compose.yaml run --rm api keys create --name admin --scope admin
#
# The API listens beyond loopback, so it needs a key: create one (above)
# before the first `up`, or set CULDESAC_ALLOW_ANONYMOUS=1 to run open.
name: culdesac

x-database: &database
  CULDESAC_DATABASE: postgres://culdesac:culdesac@postgres:5432/culdesac
  # One value everywhere: a worker that stops heartbeating loses its jobs
  # to another this long after.
  CULDESAC_LEASE_MS: "15000"

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: culdesac
      POSTGRES_PASSWORD: culdesac
      POSTGRES_DB: culdesac
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "culdesac", "-d", "culdesac"]
      interval: 5s
      timeout: 3s
      retries: 20

  # API only: admits, serves reads and streams; runs no job.
  api:
    build: ..
    command: ["serve", "--workers", "0"]
    environment:
      <<: *database
      CULDESAC_LISTEN: 0.0.0.0:8080
    ports:
      - "8080:8080"
    depends_on:
      postgres:
        condition: service_healthy
    # The image's HEALTHCHECK probes /readyz on CULDESAC_LISTEN.

  # Workers only: claim jobs from the shared queue, no HTTP API.
  worker:
    build: ..
    command: ["worker", "--health-listen", "0.0.0.0:9090"]
    environment:
      <<: *database
    deploy:
      replicas: 2
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "/usr/local/bin/culdesac", "healthcheck", "--url", "http://127.0.0.1:9090/healthz"]
      interval: 15s
      timeout: 3s
      start_period: 10s
      retries: 3
    # SIGTERM drains: running jobs stop at a safe point and go back to the
    # queue; give a long episode's sample time to get there.
    stop_grace_period: 30s

volumes:
  pgdata:
