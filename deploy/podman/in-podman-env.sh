#!/bin/bash
# Run one command (podman, podman-compose, ...) with the settings of podman-env.sh:
#   deploy/podman/in-podman-env.sh podman-compose -f docker-compose.yml up -d server
set -euo pipefail
# shellcheck source=podman-env.sh
source "$(dirname "$0")/podman-env.sh"
modgait_podman_namespace "$@"
exec "$@"
