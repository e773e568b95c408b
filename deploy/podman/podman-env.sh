# Sourced by the scripts beside it: how podman runs on a host without systemd or cgroup
# delegation (a CI runner, a container, a gVisor sandbox), where its defaults fail.
#
# - default_ulimits = [] : podman's default raises RLIMIT_NOFILE, which such hosts refuse.
# - a private mount namespace without the cgroup2 `unified` mount: on a hybrid cgroup
#   layout podman otherwise tries to create cgroups there and fails; containers run with
#   --cgroups=disabled instead.
# On an ordinary Linux host with podman these settings are harmless. in-podman-env.sh runs
# any command (podman, podman-compose) with them.

MODGAIT_PODMAN_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
export CONTAINERS_CONF="${CONTAINERS_CONF:-$MODGAIT_PODMAN_DIR/containers.conf}"

# Re-exec the calling script in a private mount namespace with the cgroup2 `unified`
# mount removed (only where there is one: hybrid cgroup v1/v2 hosts).
modgait_podman_namespace() {
    if [[ -z "${MODGAIT_PODMAN_NS:-}" ]] && grep -q ' /sys/fs/cgroup/unified cgroup2 ' /proc/mounts; then
        export MODGAIT_PODMAN_NS=1
        exec unshare -m --propagation private bash -c \
            'umount /sys/fs/cgroup/unified && exec "$0" "$@"' "$0" "$@"
    fi
}
