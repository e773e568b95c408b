# syntax=docker/dockerfile:1
# The modgait image: one image for the task server, workers and task managers.
#   docker run --rm modgait server --help
#   docker run --rm -e MODGAIT_SERVER=http://host:8642 -e MODGAIT_TOKEN=... modgait worker
# docker-compose.yml next to this file wires MongoDB, the server and workers together;
# docs/deploy.md explains the whole deployment.

# ---- build stage: wheels for the project and every dependency -------------------
# pybullet publishes manylinux wheels for CPython 3.11 on x86_64, so pip normally just
# downloads it. On other architectures (e.g. an aarch64 lab machine) pip compiles it from
# source, which needs a C++ compiler: building in a throw-away stage keeps the compiler
# out of the runtime image in both cases.
FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN apt-get update \
 && apt-get install -y --no-install-recommends build-essential \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
# Only what the package needs (see .dockerignore): metadata first, then the packages.
COPY pyproject.toml setup.py README.md ./
COPY protocol ./protocol
COPY modgait ./modgait
COPY sim ./sim
COPY server ./server
COPY worker ./worker
COPY taskmanager ./taskmanager
# The server extra too: this one image runs the server as well as workers and task managers.
RUN pip wheel --wheel-dir /wheels '.[server]'

# ---- runtime stage ----------------------------------------------------------------
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
# Install from the wheels only (--no-index): the runtime stage never compiles anything
# and installs exactly what the build stage resolved. The bind mount keeps /wheels out
# of the image layers.
RUN --mount=type=bind,from=build,source=/wheels,target=/wheels \
    pip install --no-index --find-links /wheels 'modgait[server]' \
 && modgait --version

# An unprivileged user owns the data directory (the embedded SQLite store and any
# artifacts when the server runs without MongoDB). Nothing runs as root.
RUN groupadd --system --gid 10001 modgait \
 && useradd --system --uid 10001 --gid modgait --home-dir /home/modgait --create-home \
      --shell /usr/sbin/nologin modgait \
 && mkdir -p /data \
 && chown modgait:modgait /data
ENV MODGAIT_DATA_DIR=/data \
    MODGAIT_PORT=8642
WORKDIR /data
# No VOLUME here: only the server keeps state in /data, so docker-compose.yml mounts a
# volume on the server service alone; an image-level VOLUME would give every worker and
# task manager container an anonymous volume that nothing ever uses.
USER modgait:modgait
EXPOSE 8642
ENTRYPOINT ["modgait"]
CMD ["--help"]
