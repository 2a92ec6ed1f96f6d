# hopper-calib: the `hopper` binary (API, scheduler, worker, CLI) in a slim runtime image.
# Build from the repository root:  docker build -f docker/Dockerfile -t hopper-calib .

# --- build stage -------------------------------------------------------------------------
FROM rust:1-bookworm AS build
WORKDIR /src
# Manifests first so the dependency layer is cached across source edits.
COPY Cargo.toml Cargo.lock ./
COPY crates crates
COPY services services
COPY tests tests
COPY migrations migrations
RUN cargo build --release --locked -p hopper-cli \
 && cp target/release/hopper /usr/local/bin/hopper \
 && strip /usr/local/bin/hopper

# --- runtime stage -----------------------------------------------------------------------
FROM debian:bookworm-slim AS runtime
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates tini \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --create-home --home-dir /data hopper \
 && mkdir -p /beds && chown hopper /beds
COPY --from=build /usr/local/bin/hopper /usr/local/bin/hopper
USER hopper
WORKDIR /data
VOLUME ["/data", "/beds"]
EXPOSE 8080
ENV RUST_LOG=info
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/hopper"]
# The API with no local workers: scale the `worker` service of compose.yaml instead. On
# 0.0.0.0 it refuses to start unless HOPPER_USER_TOKEN and HOPPER_WORKER_TOKEN are set.
CMD ["serve", "--bind", "0.0.0.0:8080", "--db", "/data/hopper.db", "--workers", "0"]
