# coldforge's container image (docs/distributed.md): the release binary with the fastest JPEG encoder
# (libjpeg-turbo, feature `turbojpeg`), on a slim Debian with only the library it links.
#   docker build -t your-registry/coldforge:0.1.0 .
#   docker run --rm -v "$PWD/data:/data" your-registry/coldforge:0.1.0 verify /data/shards

FROM rust:1.95-bookworm AS build
RUN apt-get update \
 && apt-get install -y --no-install-recommends libturbojpeg0-dev pkg-config \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# --locked: exactly the dependency versions of Cargo.lock, as CI builds them.
RUN cargo build --release --locked --features turbojpeg --bin coldforge \
 && strip target/release/coldforge

FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends libturbojpeg0 \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/coldforge /usr/local/bin/coldforge
# Progress goes to the log as plain lines (stderr is not a terminal); SIGTERM stops cleanly.
ENTRYPOINT ["coldforge"]
CMD ["--help"]
