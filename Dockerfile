# granular-ms on Debian 13 (trixie) with Debian's FEniCSx, run as the user granular (uid 1000).
#   docker build -t granular-ms .
#   docker run --rm granular-ms info
#   mkdir -p out && docker run --rm -v "$PWD/out:/work/out" --user "$(id -u):$(id -g)" granular-ms \
#       demo dem-multiscale --particles 300 --axial-strain 0.02 --inertial-number 5e-3 --out /work/out/dem
#   docker run --rm -v "$PWD/out:/work/out" --user "$(id -u):$(id -g)" granular-ms \
#       demo dem-multiscale --out /work/out/dem-1800      # the full case: 1800 spheres, minutes
#   docker run --rm --entrypoint mpirun granular-ms -n 2 granular-ms triaxial \
#       /opt/granular-ms/demos/triaxial_constant.toml --out /work/triaxial
# The image runs the same set-up script as a machine does (scripts/setup), so what `make test`
# checks on Debian 13 is what the image contains.
#
# Build arguments:
#   BASE                    the Debian 13 image to start from (scripts/test-docker passes a
#                           debootstrapped one when no registry is reachable)
#   DEBIAN_MIRROR           if set, apt uses this mirror (e.g. http://deb.debian.org/debian) for
#                           the release and its -updates suite
#   DEBIAN_SECURITY_MIRROR  if set with DEBIAN_MIRROR, the mirror of the -security suite
#   EXTRA_CA_CERTS          PEM certificates pip trusts while the project is installed (a
#                           network whose proxy inspects TLS); the image does not keep them
ARG BASE=debian:trixie-slim
FROM ${BASE}

ARG DEBIAN_MIRROR=
ARG DEBIAN_SECURITY_MIRROR=
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# apt as in Debian's slim images: no documentation, manual pages, translations or recommended
# packages. Nor files that the -dev and tool packages FEniCSx depends on bring but that nothing
# here uses: static libraries (nothing links statically; the C runtime's piece that every link
# needs is kept), the Boost headers (the JIT compiles C forms only), valgrind and the C
# library's debugging symbols, gcc's lto-dump, PETSc's documentation scripts (MathJax) and
# OpenCASCADE's sample data. Then the Debian packages, in their own layer, so that code changes
# do not reinstall them.
WORKDIR /opt/granular-ms
COPY scripts/setup scripts/setup
RUN set -eu; \
    printf '%s\n' \
      'path-exclude /usr/share/doc/*' \
      'path-include /usr/share/doc/*/copyright' \
      'path-exclude /usr/share/man/*' \
      'path-exclude /usr/share/info/*' \
      'path-exclude /usr/share/locale/*' \
      'path-exclude /usr/share/lintian/*' \
      'path-exclude /usr/lib/x86_64-linux-gnu/*.a' \
      'path-include /usr/lib/x86_64-linux-gnu/libc_nonshared.a' \
      'path-exclude /usr/include/boost/*' \
      'path-exclude /usr/libexec/valgrind/*' \
      'path-exclude /usr/lib/debug/*' \
      'path-exclude /usr/bin/*lto-dump*' \
      'path-exclude /usr/share/javascript/mathjax/*' \
      'path-exclude /usr/share/opencascade/data/*' \
      > /etc/dpkg/dpkg.cfg.d/granular-ms-slim; \
    printf 'APT::Install-Recommends "false";\nAPT::Install-Suggests "false";\n' \
      > /etc/apt/apt.conf.d/90granular-ms; \
    if [ -n "$DEBIAN_MIRROR" ]; then \
      . /etc/os-release; \
      rm -f /etc/apt/sources.list /etc/apt/sources.list.d/*; \
      keyring=/usr/share/keyrings/debian-archive-keyring.gpg; \
      printf 'Types: deb\nURIs: %s\nSuites: %s %s-updates\nComponents: main\nSigned-By: %s\n' \
        "$DEBIAN_MIRROR" "$VERSION_CODENAME" "$VERSION_CODENAME" "$keyring" \
        > /etc/apt/sources.list.d/debian.sources; \
      if [ -n "$DEBIAN_SECURITY_MIRROR" ]; then \
        printf '\nTypes: deb\nURIs: %s\nSuites: %s-security\nComponents: main\nSigned-By: %s\n' \
          "$DEBIAN_SECURITY_MIRROR" "$VERSION_CODENAME" "$keyring" \
          >> /etc/apt/sources.list.d/debian.sources; \
      fi; \
    fi; \
    SETUP_NO_VENV=1 scripts/setup; \
    apt-get clean; \
    rm -rf /var/lib/apt/lists/* /var/cache/apt/* /var/cache/debconf/*-old /var/log/apt \
           /var/log/dpkg.log /var/log/alternatives.log /root/.cache

# The project, installed by the same script into /opt/granular-ms/.venv; its modules are
# compiled here, since the tree is read-only for the user who runs the image.
COPY . .
ARG EXTRA_CA_CERTS=
RUN set -eu; \
    if [ -n "$EXTRA_CA_CERTS" ]; then \
      bundle=/tmp/pip-ca-bundle.crt; \
      { cat /etc/ssl/certs/ca-certificates.crt; printf '%s\n' "$EXTRA_CA_CERTS"; } > "$bundle"; \
      export PIP_CERT="$bundle"; \
    fi; \
    scripts/setup; \
    rm -f /tmp/pip-ca-bundle.crt; \
    .venv/bin/python -m compileall -q granular_ms demos benchmarks tests; \
    rm -rf /root/.cache .cache

# The user granular, uid 1000. HOME and the caches (numba, matplotlib, the FFCx/dolfinx JIT
# under XDG_CACHE_HOME/fenics) are in a directory anyone may write to, so that
# `--user "$(id -u):$(id -g)"` with any uid works too; they start empty and fill on first use.
# /work, the working directory, is writable in the same way.
RUN set -eu; \
    useradd --uid 1000 --user-group --home-dir /home/granular --no-create-home \
            --shell /bin/bash granular; \
    mkdir -p /home/granular/.cache /work; \
    chmod 1777 /home/granular /home/granular/.cache /work
ENV HOME=/home/granular \
    XDG_CACHE_HOME=/home/granular/.cache \
    NUMBA_CACHE_DIR=/home/granular/.cache/numba \
    MPLCONFIGDIR=/home/granular/.cache/matplotlib \
    MPLBACKEND=Agg \
    PRTE_MCA_rmaps_default_mapping_policy=:oversubscribe \
    PATH=/opt/granular-ms/.venv/bin:$PATH
USER granular
WORKDIR /work
ENTRYPOINT ["granular-ms"]
CMD ["--help"]
