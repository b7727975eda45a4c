# oliviad container image: a build stage with the Debian 12 -dev packages, and a small
# runtime stage with only the shared libraries the two binaries need.
#   docker build -t olivia:dev -f docker/Dockerfile .
#   docker run -p 8080:8080 -v olivia-data:/data \
#     -v $PWD/tokens.txt:/run/secrets/olivia_tokens:ro olivia:dev
# See docker/README.md for tokens, volumes, compose and Kubernetes.

# ---- build ----------------------------------------------------------------------
FROM debian:bookworm-slim AS build
ARG JOBS=2
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      build-essential cmake pkg-config ca-certificates \
      libcpp-httplib-dev nlohmann-json3-dev libeigen3-dev libopencv-dev libpcl-dev \
      libsqlite3-dev libssl-dev \
 && rm -rf /var/lib/apt/lists/*
# The sources live at the same path in both stages: the daemon finds the web console
# (web/) and the default model (model/default) under the source directory it was built from.
WORKDIR /opt/olivia
COPY . .
RUN mkdir -p web model/default \
 && cmake -S . -B /build -DCMAKE_BUILD_TYPE=Release \
      -DOLIVIA_BUILD_TESTS=OFF -DOLIVIA_BUILD_BENCH=OFF -DOLIVIA_NATIVE=OFF \
      -DOLIVIA_DEFAULT_MODEL_DIR=/opt/olivia/model/default \
 && cmake --build /build --target oliviad olivia -j"${JOBS}" \
 && strip /build/server/oliviad /build/client/olivia
# The runtime packages are derived from what the binaries link (ldd, then dpkg -S), so
# the list stays right when a dependency changes. On Debian 12 it is libopencv-core406,
# libopencv-imgproc406, libopencv-imgcodecs406, libpcl-common1.13, libpcl-io1.13,
# libpcl-filters1.13 (and what they pull in), libsqlite3-0, libcpp-httplib0.11, libssl3,
# libgomp1, libstdc++6.
RUN set -e; for bin in /build/server/oliviad /build/client/olivia; do ldd "$bin"; done \
      | awk '$2 == "=>" && $3 ~ /^\// {print $3}' | sort -u \
      | while read -r lib; do \
          dpkg -S "$lib" 2>/dev/null || dpkg -S "$(readlink -f "$lib")" 2>/dev/null \
            || dpkg -S "/usr$lib" 2>/dev/null || echo "unowned: $lib" >&2; \
        done \
      | cut -d: -f1 | sort -u > /runtime-packages.txt; \
    test -s /runtime-packages.txt; echo "runtime packages:"; cat /runtime-packages.txt

# ---- runtime --------------------------------------------------------------------
FROM debian:bookworm-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY --from=build /runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
 && xargs -a /tmp/runtime-packages.txt apt-get install -y -qq --no-install-recommends \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/* /tmp/runtime-packages.txt \
 && useradd --system --uid 10001 --user-group --home-dir /data --no-create-home olivia \
 && mkdir -p /data && chown olivia:olivia /data
COPY --from=build /build/server/oliviad /build/client/olivia /usr/local/bin/
COPY --from=build /opt/olivia/web /opt/olivia/web
COPY --from=build /opt/olivia/model/default /opt/olivia/model/default
COPY docker/entrypoint.sh /usr/local/bin/olivia-entrypoint
COPY docker/probe.sh /usr/local/bin/olivia-probe
# Listens on all interfaces, so the daemon needs API tokens: mount a tokens file at
# /run/secrets/olivia_tokens (or set OLIVIA_TOKENS), or create tokens in the store
# first with `docker run ... olivia:dev token create --role admin --name ops`.
ENV OLIVIA_LISTEN=0.0.0.0:8080 \
    OLIVIA_DATA=/data \
    OLIVIA_SERVER=http://127.0.0.1:8080
VOLUME ["/data"]
WORKDIR /data
USER 10001:10001
EXPOSE 8080
# bash's /dev/tcp: no curl in the image.
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 CMD ["olivia-probe", "/readyz"]
ENTRYPOINT ["olivia-entrypoint"]
CMD ["serve"]
