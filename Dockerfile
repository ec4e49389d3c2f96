# The same environment as `make setup` on Debian 12, built the same way (tools/bootstrap.sh).
FROM debian:bookworm
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
        make git ca-certificates && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/fem_gouge
COPY . .
RUN bash tools/bootstrap.sh && rm -rf /var/lib/apt/lists/*
ENV PATH=/opt/fem_gouge/.venv/bin:$PATH \
    OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
CMD ["fem-gouge", "list"]
