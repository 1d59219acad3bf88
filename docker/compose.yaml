# docker compose -f docker/compose.yaml up --build
# One quadmesh service: 2 CPUs, 2 GiB, read-only root filesystem, non-root, healthcheck on /healthz.
name: quadmesh
services:
  quadmesh:
    build:
      context: ..
      dockerfile: Dockerfile
    image: quadmesh:latest
    ports:
      - "8080:8080"
    environment:
      QUADMESH_LISTEN: "0.0.0.0:8080"
      QUADMESH_WORKERS: "2"          # = the CPU limit
      QUADMESH_QUEUE: "8"            # 4 x workers
      QUADMESH_QUEUE_TIMEOUT_MS: "30000"
      QUADMESH_DEADLINE_MS: "60000"
      QUADMESH_MAX_DEADLINE_MS: "120000"
      QUADMESH_LOG_FORMAT: "json"
    user: "10001:10001"
    read_only: true
    tmpfs:
      - /tmp:size=16m
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 2g
        reservations:
          cpus: "1"
          memory: 256m
    healthcheck:
      test: ["CMD", "quadmesh", "health"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 5s
    # SIGTERM drains; the longest job (QUADMESH_MAX_DEADLINE_MS) must fit in the grace period
    stop_signal: SIGTERM
    stop_grace_period: 130s
    restart: unless-stopped
