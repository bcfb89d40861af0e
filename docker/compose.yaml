# qmap-server with its data in a named volume. From the repository root:
#   docker compose -f docker/compose.yaml up -d --build
#   curl -fsS http://127.0.0.1:8080/healthz
services:
  qmap:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: qmap-server:latest
    # Published on loopback only: put a TLS reverse proxy in front for other
    # machines (clients/README.md), or change to "8080:8080" on a trusted network.
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - qmap-data:/var/lib/qmap
      # API keys: uncomment, create ./api-keys (one key per line, optional
      # name) and add "--api-keys", "/etc/qmap/api-keys" to command.
      # - ./api-keys:/etc/qmap/api-keys:ro
    command: ["--max-upload-mb", "256", "--retention-hours", "72"]
    restart: unless-stopped
    # Running jobs finish or go back to the queue on SIGTERM: give them time.
    stop_grace_period: 60s

volumes:
  qmap-data:
