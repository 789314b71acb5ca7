---
# Two s2h replicas behind nginx, one PostgreSQL shared by both (rig registry + job queue).
#   S2H_API_KEYS='tenant:key' S2H_DB_PASSWORD=... docker compose -f docker/compose.yml up --build
# then http://127.0.0.1:8080 (nginx round-robins the replicas; either runs any job).
name: s2h

x-s2h: &s2h
  image: s2h:local
  build:
    context: ..
    dockerfile: docker/Dockerfile
  environment:
    S2H_DATABASE_URL: postgresql://s2h:${S2H_DB_PASSWORD:?set S2H_DB_PASSWORD}@postgres:5432/s2h
    S2H_API_KEYS: ${S2H_API_KEYS:?set S2H_API_KEYS to tenant:key[,tenant:key]}
    S2H_WORKERS: "2"
    S2H_JOB_LEASE_S: "30"
  depends_on:
    migrate:
      condition: service_completed_successfully
  restart: unless-stopped
  stop_grace_period: 60s

services:
  postgres:
    image: postgres:15-bookworm
    environment:
      POSTGRES_USER: s2h
      POSTGRES_DB: s2h
      POSTGRES_PASSWORD: ${S2H_DB_PASSWORD:?set S2H_DB_PASSWORD}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U s2h -d s2h"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  migrate:
    <<: *s2h
    command: ["python", "-m", "service.store.pg_migrate"]
    depends_on:
      postgres:
        condition: service_healthy
    restart: "no"

  s2h-a:
    <<: *s2h

  s2h-b:
    <<: *s2h

  lb:
    image: nginx:1.27-alpine
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "127.0.0.1:8080:8080"
    depends_on:
      - s2h-a
      - s2h-b
    restart: unless-stopped

volumes:
  pgdata:
