# Multi-stage image on Debian 12. The build stage uses the project's own `make deps` and build; the runtime
# stage carries the programs and their runtime libraries only, runs i2p-server as a non-root user, and checks
# its health with `i2p-client health`. Not built on the development machines (no Docker engine there); a test
# (Dockerfile.RuntimePackagesCoverEveryLibraryTheProgramsLoad) checks the runtime package list against `ldd`.
#   docker build -t i2p-server:latest .                       (CPU nodes: the last stage, `cpu` = `runtime`)
#   docker build --target runtime-gpu -t i2p-server:gpu \
#     --build-context libtorch=/path/to/libtorch-cxx11-abi-cu121 .   (GPU nodes; see the stages at the end)
FROM debian:bookworm AS build
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends make sudo ca-certificates && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN make deps && make build BUILD_DIR=/build

FROM debian:bookworm-slim AS runtime
# The packages of the libraries the programs link directly (readelf NEEDED + dpkg -S on the built binaries,
# 2026-12-14); apt brings their own dependencies. libpcl-io (i2p-client's .pcd reader) pulls in VTK.
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends \
      libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libopencv-calib3d406 libspdlog1.10 libfmt9 \
      libpcl-common1.13 libpcl-features1.13 libpcl-filters1.13 libpcl-io1.13 libpcl-kdtree1.13 libpcl-octree1.13 \
      libpcl-sample-consensus1.13 libpcl-search1.13 \
      libgrpc++1.51 libgrpc29 libabsl20220623 libprotobuf32 libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 \
      libxxhash0 libhiredis0.14 libtorch1.13 \
    && rm -rf /var/lib/apt/lists/*
RUN useradd --system --uid 10001 i2p
COPY --from=build /build/server/i2p-server /build/client/i2p-client /build/bench/i2p-null-server \
                  /build/tools/i2p-eval /build/tools/i2p-synth /build/tools/i2p-train /usr/local/bin/
USER i2p
# gRPC and Prometheus /metrics.
EXPOSE 50051 8002 8081
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s \
  CMD ["/usr/local/bin/i2p-client", "health", "--server", "127.0.0.1:50051", "--timeout-ms", "2000"]
ENTRYPOINT ["/usr/local/bin/i2p-server"]
CMD ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:8002"]

# ---------------------------------------------------------------------------------------------- GPU nodes
# Debian's LibTorch is CPU-only. For GPU nodes, unpack PyTorch's C++ distribution built for CUDA
# (libtorch-cxx11-abi-shared-with-deps-*-cu121.zip from pytorch.org; it bundles the CUDA runtime, cuBLAS and
# cuDNN) and pass it as the build context `libtorch`. The build then finds it through CMAKE_PREFIX_PATH; the
# learned `dpa` engine and its CUDA lanes (issue 6) use it. Until that engine lands, this image builds the
# same programs as the CPU one and i2p-server refuses --device cuda:N at start-up, saying why.
# The NVIDIA container toolkit injects the driver at run time (docker run --gpus all, or nvidia.com/gpu in
# Kubernetes: deploy/k8s/deployment-gpu.yaml).
FROM build AS build-gpu
COPY --from=libtorch . /opt/libtorch
RUN cmake -S /src -B /build-gpu -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=/opt/libtorch \
    && cmake --build /build-gpu

FROM runtime AS runtime-gpu
USER root
COPY --from=build-gpu /opt/libtorch/lib /opt/libtorch/lib
COPY --from=build-gpu /build-gpu/server/i2p-server /usr/local/bin/
ENV LD_LIBRARY_PATH=/opt/libtorch/lib NVIDIA_VISIBLE_DEVICES=all NVIDIA_DRIVER_CAPABILITIES=compute,utility
USER i2p

# The last stage is what a plain `docker build .` produces: the CPU image (the GPU stages above are skipped).
FROM runtime AS cpu
