# PostgreSQL + a migration step + the app + a job worker (one image). Validate with
# `docker-compose config`; deploying: docs/install.md ("Deploying"), settings in .env.example.
# Nothing has a default secret: POSTGRES_PASSWORD and GAITLOOP_SECRET_KEY must be set.
# Ports are published on 127.0.0.1 (for a reverse proxy on this host doing HTTPS); set
# PUBLISH_ADDRESS to publish elsewhere.
x-gaitloop-env: &gaitloop-env
  GAITLOOP_DATABASE_URL: postgresql+psycopg://gaitloop:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@db:5432/gaitloop
  GAITLOOP_SECRET_KEY: ${GAITLOOP_SECRET_KEY:?set GAITLOOP_SECRET_KEY}
  GAITLOOP_JOB_QUEUE: procrastinate

services:
  db:
    image: postgres:16
    restart: unless-stopped
    environment:
      POSTGRES_USER: gaitloop
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: gaitloop
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U gaitloop -d gaitloop"]
      interval: 5s
      timeout: 5s
      retries: 10

  # Runs the migrations once and exits; app and worker start only after it succeeded.
  migrate:
    build: .
    restart: "no"  # a one-shot step; a failed migration stops `up` instead of looping
    depends_on:
      db:
        condition: service_healthy
    environment:
      <<: *gaitloop-env
    command: ["gaitloop", "db", "upgrade"]

  app:
    build: .
    restart: unless-stopped
    depends_on:
      db:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    environment:
      <<: *gaitloop-env
      GAITLOOP_HOST: 0.0.0.0
      GAITLOOP_PORT: "8000"
      GAITLOOP_VIEWER_PORT: "8081"
      GAITLOOP_WORKERS: ${GAITLOOP_WORKERS:-2}
      # Session cookies only over HTTPS (the reverse proxy); 0 only for plain-HTTP trials.
      GAITLOOP_COOKIE_SECURE: ${GAITLOOP_COOKIE_SECURE:-true}
      # Reverse proxies whose X-Forwarded-For is believed (login limit); empty: none. uvicorn
      # gets the same list for X-Forwarded-Proto (https viewer URLs) and X-Forwarded-For.
      GAITLOOP_TRUSTED_PROXIES: ${GAITLOOP_TRUSTED_PROXIES:-}
      FORWARDED_ALLOW_IPS: ${GAITLOOP_TRUSTED_PROXIES:-}
    command: ["gaitloop", "serve"]
    ports:
      - "${PUBLISH_ADDRESS:-127.0.0.1}:8000:8000"
      - "${PUBLISH_ADDRESS:-127.0.0.1}:8081:8081"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4)"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 30s

  worker:
    build: .
    restart: unless-stopped
    depends_on:
      db:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    environment:
      <<: *gaitloop-env
    command: ["gaitloop", "worker", "--concurrency", "1"]
    # Healthy while the database answers and a worker sent procrastinate's heartbeat (every
    # 10 s) within the last 60 s. With several replicas this says that some worker is alive.
    healthcheck:
      test: ["CMD", "python", "-c", "import psycopg; from gaitloop.config import get_settings; from gaitloop.db.engine import conninfo; c = psycopg.connect(conninfo(get_settings().database_url), connect_timeout=4); n = c.execute(\"SELECT count(*) FROM procrastinate_workers WHERE last_heartbeat > now() - interval '60 seconds'\").fetchone()[0]; raise SystemExit(0 if n else 1)"]
      interval: 30s
      timeout: 10s
      retries: 3
      start_period: 30s
    deploy:
      replicas: 1

volumes:
  pgdata:
