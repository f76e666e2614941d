# coldforge's container image (docs/distributed.md): the default release build — its own JPEG encoder,
# the fastest this project has measured (docs/performance.md) — on a slim Debian, with nothing else to
# install: the binary links only libc, libm and libgcc_s, which every Debian has.
#   docker build -t your-registry/coldforge:0.1.0 .
#   docker run --rm -v "$PWD/data:/data" your-registry/coldforge:0.1.0 verify /data/shards

FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
# --locked: exactly the dependency versions of Cargo.lock, as CI builds them.
RUN cargo build --release --locked --bin coldforge \
 && strip target/release/coldforge

FROM debian:bookworm-slim
COPY --from=build /src/target/release/coldforge /usr/local/bin/coldforge
# Progress goes to the log as plain lines (stderr is not a terminal); SIGTERM stops cleanly.
ENTRYPOINT ["coldforge"]
CMD ["--help"]
