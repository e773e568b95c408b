#!/bin/bash
# Build the modgait image with podman where no image registry is reachable.
#
#   deploy/podman/build-image.sh            # as root; makes python:3.11-slim, then modgait:latest
#
# The Dockerfile starts FROM python:3.11-slim. Without a registry that base is made here:
# Debian 12 (bookworm, which ships Python 3.11) by debootstrap, with a virtualenv at
# /usr/local so that `python` and `pip` are on PATH and `pip install` installs into
# /usr/local as in the official image; then it is imported under that name. The
# Dockerfile itself is the one a Docker user builds with, unchanged.
#
# Environment: DEBIAN_MIRROR (default: deb.debian.org), MODGAIT_IMAGE (default
# modgait:latest), MODGAIT_BASE_REBUILD=1 to make the base again although it exists.
# The host's own CA certificates (/usr/local/share/ca-certificates) are trusted in the
# base too, so pip works behind a TLS-inspecting proxy that the host trusts.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
# shellcheck source=podman-env.sh
source "$here/podman-env.sh"
modgait_podman_namespace "$@"

base=python:3.11-slim
image="${MODGAIT_IMAGE:-modgait:latest}"
mirror="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"

for tool in podman debootstrap; do
    command -v "$tool" >/dev/null || { echo "$tool is missing: apt-get install podman debootstrap" >&2; exit 1; }
done
[[ "$(id -u)" == 0 ]] || { echo "run as root (debootstrap and podman's storage)" >&2; exit 1; }

seconds() { date +%s; }
start=$(seconds)

if [[ -n "${MODGAIT_BASE_REBUILD:-}" ]] || ! podman image exists "$base"; then
    echo "== base image $base: debootstrap bookworm (minbase) + python3, venv at /usr/local =="
    rootfs="$(mktemp -d)"
    trap 'rm -rf "$rootfs"' EXIT
    debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
        bookworm "$rootfs" "$mirror" >"$rootfs.debootstrap.log" 2>&1 \
        || { tail -30 "$rootfs.debootstrap.log" >&2; exit 1; }
    rm -f "$rootfs.debootstrap.log"
    if compgen -G "/usr/local/share/ca-certificates/*.crt" >/dev/null; then
        cp /usr/local/share/ca-certificates/*.crt "$rootfs/usr/local/share/ca-certificates/"
    fi
    # The official image's layout: python, pip and installed scripts in /usr/local/bin,
    # pip not restricted by Debian's EXTERNALLY-MANAGED marker (a venv has none).
    chroot "$rootfs" /bin/sh -euc '
        update-ca-certificates >/dev/null
        python3 -m venv /usr/local
        printf "[global]\ncert = /etc/ssl/certs/ca-certificates.crt\n" > /etc/pip.conf
        apt-get clean
        rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /usr/share/doc/* /usr/share/man/*
        /usr/local/bin/pip --version
    '
    tar -C "$rootfs" -c . | podman import \
        --change 'ENV PATH=/usr/local/bin:/usr/local/sbin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'ENV LANG=C.UTF-8' \
        --change 'CMD ["python3"]' \
        - "$base" >/dev/null
    # the fully qualified name too, so that no FROM spelling makes podman look for a registry
    podman tag "$base" "docker.io/library/$base"
    rm -rf "$rootfs"
    trap - EXIT
    echo "base image made in $(( $(seconds) - start )) s"
fi

echo "== $image from $repo/Dockerfile =="
build_start=$(seconds)
# --no-cache: podman 4.3 (buildah) leaves the wheels bind-mounted from the build stage out of
# the runtime stage's cache key, so a cached `pip install` layer would keep the previous
# build's modgait even after its sources changed (Docker's BuildKit keys on them)
podman build --isolation chroot --network host --pull=never --no-cache -t "$image" "$repo"
echo "image built in $(( $(seconds) - build_start )) s (all: $(( $(seconds) - start )) s)"
# the image must carry this checkout's code, not an older build's
inside=$(podman run --rm --network host --entrypoint python "$image" -c \
  "import hashlib, modgait.sim.problem as m; print(hashlib.sha256(open(m.__file__, 'rb').read()).hexdigest())")
here=$(sha256sum "$repo/sim/problem.py" | cut -d' ' -f1)
if [ "$inside" != "$here" ]; then
  echo "$image holds another modgait than $repo (sim/problem.py differs)" >&2
  exit 1
fi
podman image ls --format '{{.Repository}}:{{.Tag}} {{.Size}}' | grep -E "^(localhost/)?(modgait|python)" || true
