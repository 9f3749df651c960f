# The `ascent` executable in a small image, for campaign workers on a cluster
# (deploy/kubernetes/workers.yaml) or anywhere Docker runs:
#   docker build -f deploy/container/Dockerfile -t ascent .
#   docker run --rm ascent worker --connect tcp/<coordinator-host>:7447 --idle-exit-s 120
# Everything a worker needs comes with the executable or over the bus (each case's launch
# file); a case that names a vehicle folder needs it mounted at the same path.
FROM rust:1.89-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin ascent

FROM debian:bookworm-slim
COPY --from=build /src/target/release/ascent /usr/local/bin/ascent
USER 65534:65534
WORKDIR /tmp
ENTRYPOINT ["ascent"]
