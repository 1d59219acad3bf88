# syntax=docker/dockerfile:1
# quadmesh: build a release binary, run it as a non-root user on a slim Debian.
#   docker build -t quadmesh .
#   docker run --rm -p 8080:8080 --read-only quadmesh
# The image's default command is `quadmesh serve`; `docker run IMAGE mesh ...` runs another subcommand.

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin quadmesh \
 && cp target/release/quadmesh /usr/local/bin/quadmesh

FROM debian:bookworm-slim
RUN groupadd --system --gid 10001 quadmesh \
 && useradd --system --uid 10001 --gid 10001 --no-create-home --home-dir /nonexistent \
      --shell /usr/sbin/nologin quadmesh
COPY --from=build /usr/local/bin/quadmesh /usr/local/bin/quadmesh
USER 10001:10001
ENV QUADMESH_LISTEN=0.0.0.0:8080 \
    QUADMESH_LOG_FORMAT=json \
    RUST_LOG=info
EXPOSE 8080
# SIGTERM drains: running jobs finish, queued ones get 503, then exit 0 (give `docker stop -t` a job deadline).
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 CMD ["quadmesh", "health"]
ENTRYPOINT ["quadmesh"]
CMD ["serve"]
