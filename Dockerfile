# Multi-stage image on Debian 12. The build stage uses the project's own `make deps` and build; the runtime
# stage carries the programs (i2p-eval, i2p-synth) and the runtime libraries only. The service entrypoint, health check and CUDA
# variant arrive with the deployment issue. Not built on the development machines (no Docker engine there).
FROM debian:bookworm AS build
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends make sudo ca-certificates && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN make deps && make build BUILD_DIR=/build

FROM debian:bookworm-slim AS runtime
# The packages of the libraries the programs link directly (`ldd` + `dpkg -S` on the built binaries, 2026-12-14);
# apt brings their own dependencies.
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends \
      libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libspdlog1.10 libfmt9 \
      libpcl-common1.13 libpcl-features1.13 libpcl-filters1.13 libpcl-kdtree1.13 libpcl-octree1.13 \
      libpcl-sample-consensus1.13 libpcl-search1.13 \
    && rm -rf /var/lib/apt/lists/*
RUN useradd --system --uid 10001 i2p
COPY --from=build /build/tools/i2p-eval /build/tools/i2p-synth /usr/local/bin/
USER i2p
ENTRYPOINT ["/usr/local/bin/i2p-eval"]
CMD ["--help"]
