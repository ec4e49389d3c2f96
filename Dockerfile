# The same environment as `make setup`, built the same way (tools/bootstrap.sh), on Debian 12
# (bookworm, dolfinx 0.5.2; the default) or 13 (trixie, dolfinx 0.9):
#   docker build --build-arg DEBIAN_RELEASE=trixie -t fem_gouge:trixie .
# Without a Docker engine, tools/docker.sh builds and tries it with buildah. Where pip's index is
# reached through a proxy with its own certificate, the CA bundle and a pip.conf naming it are
# mounted read-only at build time (buildah bud -v, as tools/docker.sh does): the image holds neither.
ARG DEBIAN_RELEASE=bookworm
FROM debian:${DEBIAN_RELEASE}
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
        make git ca-certificates && apt-get clean && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/fem_gouge
COPY . .
RUN bash tools/bootstrap.sh && apt-get clean && rm -rf /var/lib/apt/lists/* /root/.cache/pip
ENV PATH=/opt/fem_gouge/.venv/bin:$PATH \
    OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
CMD ["fem-gouge", "list"]
