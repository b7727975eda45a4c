# oliviad container image: a build stage with the Debian 12 -dev packages, and a runtime
# image with only the files the two binaries load (their shared-library closure, copied,
# not installed as packages), flattened onto a trimmed bookworm-slim.
#   docker build -t olivia:dev -f docker/Dockerfile .
#   docker run -p 8080:8080 -v olivia-data:/data \
#     -v $PWD/tokens.txt:/run/secrets/olivia_tokens:ro olivia:dev
# See docker/README.md for tokens, volumes, compose, Kubernetes and what is in the image.

# ---- build ----------------------------------------------------------------------
FROM debian:bookworm-slim AS build
ARG JOBS=2
ENV DEBIAN_FRONTEND=noninteractive
# The base image's packages, before anything is installed: their libraries are already in
# the runtime stage, so docker/runtime-closure.sh leaves them out.
RUN dpkg-query -W -f='${binary:Package}=${Version}\n' | sort > /base-packages.txt \
 && apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      build-essential cmake pkg-config ca-certificates \
      libcpp-httplib-dev nlohmann-json3-dev libeigen3-dev libopencv-dev libpcl-dev \
      libsqlite3-dev libssl-dev libcli11-dev \
 && rm -rf /var/lib/apt/lists/*
# The sources live at the same path in both stages: the daemon finds the web console
# (web/) and the default model (model/default) under the source directory it was built from.
WORKDIR /opt/olivia
COPY . .
RUN mkdir -p web model/default \
 && cmake -S . -B /build -DCMAKE_BUILD_TYPE=Release \
      -DOLIVIA_BUILD_TESTS=OFF -DOLIVIA_BUILD_BENCH=OFF -DOLIVIA_NATIVE=OFF \
      -DOLIVIA_DEFAULT_MODEL_DIR=/opt/olivia/model/default \
      -DCMAKE_EXE_LINKER_FLAGS=-Wl,--as-needed \
 && cmake --build /build --target oliviad olivia -j"${JOBS}" \
 && strip /build/server/oliviad /build/client/olivia
# --as-needed (Debian's gcc-12 default, explicit here) keeps only the libraries the
# binaries call: PCL's common and io (PCD files) but not filters, search, kdtree, octree.
# The runtime files: the ldd closure of the two binaries, less what the base image has,
# with each owning package's copyright file (docker/runtime-closure.sh).
RUN bash docker/runtime-closure.sh --base /base-packages.txt --out /runtime-root \
      /build/server/oliviad /build/client/olivia \
 && mkdir -p /runtime-root/etc/ssl/certs /runtime-root/usr/share/doc/ca-certificates \
 && cp /etc/ssl/certs/ca-certificates.crt /runtime-root/etc/ssl/certs/ \
 && cp /usr/share/doc/ca-certificates/copyright /runtime-root/usr/share/doc/ca-certificates/

# ---- runtime --------------------------------------------------------------------
# The base, trimmed as Debian's official slim image is (no apt lists or cached .debs, no
# man pages, info or translations, no docs but the copyright files), with the closure.
FROM debian:bookworm-slim AS rootfs
RUN rm -rf /var/lib/apt/lists/* /var/cache/apt/* /var/cache/debconf/*-old /var/log/*.log \
      /usr/share/man/* /usr/share/info/* /usr/share/groff/* /usr/share/lintian/* \
 && find /usr/share/locale -mindepth 1 -maxdepth 1 ! -name locale.alias -exec rm -rf {} + \
 && find /usr/share/doc -mindepth 1 -type f ! -name copyright -delete \
 && find /usr/share/doc -mindepth 1 -type d -empty -delete
COPY --from=build /runtime-root /
COPY --from=build /build/server/oliviad /build/client/olivia /usr/local/bin/
COPY --from=build /opt/olivia/web /opt/olivia/web
COPY --from=build /opt/olivia/model/default /opt/olivia/model/default
COPY docker/entrypoint.sh /usr/local/bin/olivia-entrypoint
COPY docker/probe.sh /usr/local/bin/olivia-probe
# Every library resolves, and both binaries start, or the build stops here.
RUN ldconfig \
 && if ldd /usr/local/bin/oliviad /usr/local/bin/olivia | grep 'not found'; then exit 1; fi \
 && oliviad --version && olivia --version \
 && useradd --system --uid 10001 --user-group --home-dir /data --no-create-home olivia \
 && mkdir -p /data && chown olivia:olivia /data

# One layer: the base image's own layers (apt lists, cached .debs) are not carried along.
FROM scratch AS runtime
COPY --from=rootfs / /
# Listens on all interfaces, so the daemon needs API tokens: mount a tokens file at
# /run/secrets/olivia_tokens (or set OLIVIA_TOKENS), or create tokens in the store
# first with `docker run ... olivia:dev token create --role admin --name ops`.
# SSL_CERT_FILE: the CA bundle for an https:// teacher URL.
ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt \
    OLIVIA_LISTEN=0.0.0.0:8080 \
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
