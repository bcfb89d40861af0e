# qmap-server image: build on Debian 12 with the same packages as the README's
# set-up (docker/install-deps.sh), run on Debian 12 with only the runtime
# libraries. Build from the repository root:
#   docker build -f docker/Dockerfile -t qmap-server .
#   docker run -p 127.0.0.1:8080:8080 -v qmap-data:/var/lib/qmap qmap-server
# (or docker compose -f docker/compose.yaml up). See docker/README.md.

FROM debian:bookworm-slim AS build
# The shared install script first, alone, so the package layer is cached
# while the sources change.
COPY docker/install-deps.sh /src/docker/install-deps.sh
RUN bash /src/docker/install-deps.sh \
 && rm -rf /var/lib/apt/lists/*
COPY . /src
RUN cmake -S /src -B /build -DCMAKE_BUILD_TYPE=Release -DQMAP_BUILD_TESTS=OFF \
 && cmake --build /build -j"$(nproc)" --target qmap-server qmap \
 && install -D -m 0755 /build/server/qmap-server /out/usr/local/bin/qmap-server \
 && install -D -m 0755 /build/server/qmap /out/usr/local/bin/qmap

FROM debian:bookworm-slim AS runtime
# Runtime libraries only: Draco, Embree (with oneTBB), OpenMesh, SQLite, cpp-httplib
# (Debian builds it as a shared library; it brings OpenSSL, zlib and brotli),
# curl for the health check.
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libdraco7 \
      libembree3-3 \
      libtbb12 \
      libopenmesh1 \
      libsqlite3-0 \
      libcpp-httplib0.11 \
      curl \
      ca-certificates \
 && rm -rf /var/lib/apt/lists/*
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/qmap \
      --shell /usr/sbin/nologin qmap \
 && mkdir -p /var/lib/qmap \
 && chown qmap:qmap /var/lib/qmap
COPY --from=build /out/ /
USER qmap
WORKDIR /var/lib/qmap
# Jobs, meshes and results (SQLite database + files): keep them in a volume.
VOLUME ["/var/lib/qmap"]
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
  CMD ["curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/healthz"]
# The server binds 127.0.0.1 unless told otherwise; in a container it must
# listen on every interface for the published port to reach it. Add flags
# after the image name (or in compose's command:), e.g. --api-keys FILE.
ENTRYPOINT ["qmap-server", "--host", "0.0.0.0", "--port", "8080", "--data-dir", "/var/lib/qmap"]
CMD []
