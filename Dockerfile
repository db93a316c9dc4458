# granular-ms on Debian 13 (trixie), with Debian's FEniCSx.
#   docker build -t granular-ms .
#   docker run --rm -v "$PWD/results:/work/results" granular-ms demo dem-multiscale --out /work/results
#   docker run --rm granular-ms info
# The image runs the same set-up script as a machine does (scripts/setup), so what is tested
# by `make test` on Debian 13 is what the image contains.
FROM debian:trixie

ENV DEBIAN_FRONTEND=noninteractive \
    MPLBACKEND=Agg \
    OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OMPI_MCA_rmaps_base_oversubscribe=1 \
    XDG_CACHE_HOME=/opt/granular-ms/.cache \
    NUMBA_CACHE_DIR=/opt/granular-ms/.cache/numba

WORKDIR /opt/granular-ms
COPY scripts/setup scripts/setup
# Debian packages first, in their own layer, so that code changes do not reinstall them.
RUN SETUP_NO_VENV=1 scripts/setup && rm -rf /var/lib/apt/lists/*
COPY . .
RUN scripts/setup

ENV PATH=/opt/granular-ms/.venv/bin:$PATH
WORKDIR /work
ENTRYPOINT ["granular-ms"]
CMD ["--help"]
