# tiptrack: multi-stage build, slim non-root runtime.
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# Dependencies first, so that a source change does not rebuild them.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches tests && echo "fn main() {}" > src/main.rs && echo "" > src/lib.rs \
    && for b in crane shaping feedforward receptance; do echo "fn main() {}" > benches/$b.rs; done \
    && echo "" > tests/tests.rs \
    && (cargo build --release --locked --bin tiptrack || true)
COPY src ./src
COPY benches ./benches
COPY tests ./tests
RUN touch src/main.rs src/lib.rs && cargo build --release --locked --bin tiptrack

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 tiptrack \
    && useradd --system --uid 10001 --gid 10001 --no-create-home tiptrack
COPY --from=build /src/target/release/tiptrack /usr/local/bin/tiptrack
# Numeric, so that a runtime's "run as non-root" check can verify it.
USER 10001:10001
ENV TIPTRACK_ADDR=0.0.0.0:8080 TIPTRACK_LOG_FORMAT=json
EXPOSE 8080
# Docker's health status means "replace me when unhealthy": that is liveness (/healthz). A busy
# replica is healthy; readiness (/readyz, every slot busy) is for load balancers and Kubernetes.
HEALTHCHECK --interval=30s --timeout=3s --start-period=5s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["tiptrack"]
CMD ["serve"]
