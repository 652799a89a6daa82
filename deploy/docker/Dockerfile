# svodag: build and test on Debian bookworm, ship only the binaries.
#   docker build -f deploy/docker/Dockerfile -t svodag .
#   docker run --rm -v /srv/dags:/data -p 8080:8080 svodag --root /data --host 0.0.0.0
# The build stage installs with the project's own script and runs the test
# suite (without the tests that need a Slurm cluster, mount rights or a
# minute of fuzzing: they skip or are left out here).

FROM debian:bookworm AS build
WORKDIR /src
COPY . .
RUN bash deploy/install-deps.sh \
 && cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
 && ninja -C build \
 && ctest --test-dir build --output-on-failure -j2 -E "fuzz|slurm" \
 && mkdir -p /out/bin /out/lib \
 && cp build/apps/svodag build/apps/svodag-vdb build/apps/svodag-render build/apps/svodag-serve /out/bin/ \
 && find build -name 'libsvodag_*.so' -exec cp {} /out/lib/ \; \
 && cp build/apps/svodag-texture-reader /out/lib/ \
 && cp -r build/share /out/share

FROM debian:bookworm-slim
# The shared libraries the binaries link, and nothing to build with. Their
# versions are bookworm's (with its security updates), not pinned here.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libopenvdb10.0 libopenimageio2.4 libdraco7 libmicrohttpd12 libsqlite3-0 \
      libtbb12 libxxhash0 libgmp10 libmpfr6 libboost-iostreams1.74.0 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 999 --home-dir /data --shell /usr/sbin/nologin svodag \
 && mkdir -p /data && chown svodag:svodag /data
COPY --from=build /out/bin/ /usr/local/bin/
COPY --from=build /out/lib/ /usr/local/lib/
# The browser viewer's files, where svodag-serve in /usr/local/bin looks for them.
COPY --from=build /out/share/ /usr/local/share/
RUN ldconfig && svodag --version
USER 999
WORKDIR /data
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s CMD ["/bin/sh", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080"]
ENTRYPOINT ["svodag-serve"]
CMD ["--root", "/data", "--host", "0.0.0.0", "--port", "8080"]
