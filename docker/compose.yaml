# The calibration service: one API (SQLite on a volume) and scalable workers.
#   docker compose -f docker/compose.yaml up --build --scale worker=4
# Tokens: set HOPPER_USER_TOKEN and HOPPER_WORKER_TOKEN in the environment or an .env file;
# compose refuses to start without them (and `hopper serve` refuses 0.0.0.0 without them).
services:
  api:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: hopper-calib:latest
    command: ["serve", "--bind", "0.0.0.0:8080", "--db", "/data/hopper.db", "--workers", "0"]
    environment:
      RUST_LOG: info
      HOPPER_USER_TOKEN: ${HOPPER_USER_TOKEN:?set HOPPER_USER_TOKEN (a long random string)}
      HOPPER_WORKER_TOKEN: ${HOPPER_WORKER_TOKEN:?set HOPPER_WORKER_TOKEN (a long random string)}
    ports:
      - "8080:8080"
    volumes:
      - hopper-data:/data
    restart: unless-stopped

  worker:
    image: hopper-calib:latest
    depends_on:
      - api
    command: ["worker", "--api", "http://api:8080", "--threads", "1", "--bed-dir", "/beds"]
    environment:
      RUST_LOG: info
      HOPPER_WORKER_TOKEN: ${HOPPER_WORKER_TOKEN:?set HOPPER_WORKER_TOKEN (a long random string)}
    volumes:
      - hopper-beds:/beds
    restart: unless-stopped

volumes:
  hopper-data:
  hopper-beds:
