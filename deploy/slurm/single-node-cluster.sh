#!/bin/bash
# A throw-away single-node Slurm cluster on this machine, everything in one folder: to try
# deploy/slurm/modgait-workers.sbatch without a real cluster (tests/deploy/test_slurm_cluster.py
# runs it this way). As root, with Debian's packages: apt-get install slurm-wlm munge
#
#   deploy/slurm/single-node-cluster.sh start DIR   # munged, slurmctld, slurmd; prints SLURM_CONF
#   export SLURM_CONF=DIR/slurm.conf                # sbatch, squeue, scancel use this cluster
#   deploy/slurm/single-node-cluster.sh stop DIR    # stops the daemons (DIR stays, with the logs)
#
# The node is this host as `slurmd -C` describes it, except CPUS (default 8; CPUS= keeps
# the machine's): the node offers that many CPUs whatever the machine has
# (SlurmdParameters=config_overrides), so a 2-core machine can run an array of workers and
# a task manager job at once; nothing binds tasks to cores (TaskPlugin=task/none). Ports: SLURMCTLD_PORT / SLURMD_PORT (default: free
# ones). Its own munge key and socket, so it leaves a site's munge and Slurm alone.
set -euo pipefail

usage() { echo "usage: $0 start|stop DIR" >&2; exit 64; }
[[ $# == 2 ]] || usage
action=$1
dir=$(mkdir -p "$2" && cd "$2" && pwd)

free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

stop() {
    # first every job of this cluster (its processes belong to no daemon: they would stay)
    if [[ -s "$dir/slurmctld.pid" ]] && kill -0 "$(cat "$dir/slurmctld.pid")" 2>/dev/null; then
        local jobs
        jobs=$(SLURM_CONF="$dir/slurm.conf" squeue -h -o %A 2>/dev/null | sort -u || true)
        if [[ -n "$jobs" ]]; then
            # shellcheck disable=SC2086
            SLURM_CONF="$dir/slurm.conf" scancel --signal=KILL $jobs 2>/dev/null || true
            for _ in $(seq 150); do
                # squeue lists a job until it has left COMPLETING, i.e. its processes are gone
                [[ -z "$(SLURM_CONF="$dir/slurm.conf" squeue -h -o %A 2>/dev/null)" ]] && break
                sleep 0.2
            done
        fi
    fi
    # then the daemons of this folder only, by the pid files they wrote
    for name in slurmd slurmctld munged; do
        local pidfile="$dir/$name.pid" pid
        [[ -s "$pidfile" ]] || continue
        pid=$(cat "$pidfile")
        if kill -0 "$pid" 2>/dev/null; then
            kill -TERM "$pid" 2>/dev/null || true
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -KILL "$pid" 2>/dev/null || true
        fi
        rm -f "$pidfile"
    done
}

start() {
    for tool in munged slurmctld slurmd sinfo; do
        command -v "$tool" >/dev/null || { echo "$tool is missing: apt-get install slurm-wlm munge" >&2; exit 1; }
    done
    [[ "$(id -u)" == 0 ]] || { echo "run as root (slurmd starts jobs as their users)" >&2; exit 1; }
    id munge >/dev/null 2>&1 || { echo "no munge user: apt-get install munge" >&2; exit 1; }
    stop
    mkdir -p "$dir/munge" "$dir/state" "$dir/spool"
    chown munge:munge "$dir/munge"
    chmod 700 "$dir/munge"
    # munged refuses keys readable by others and sockets in world-writable folders
    if [[ ! -s "$dir/munge/munge.key" ]]; then
        dd if=/dev/urandom bs=1 count=1024 of="$dir/munge/munge.key" status=none
    fi
    chown munge:munge "$dir/munge/munge.key"
    chmod 400 "$dir/munge/munge.key"
    local socket="$dir/munge/munge.socket"
    munged --force --socket="$socket" --key-file="$dir/munge/munge.key" \
        --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/seed"

    local host node
    host=$(hostname -s)
    # CPUs, boards, sockets, cores, threads and memory as slurmd finds them; CPUS overrides
    node=$(slurmd -C | head -1 | sed -E "s/^NodeName=\S+ //")
    local cpus="${CPUS-8}"
    if [[ -n "$cpus" ]]; then
        node=$(sed -E "s/CPUs=[0-9]+/CPUs=$cpus/; s/ (Boards|SocketsPerBoard|CoresPerSocket|ThreadsPerCore)=[0-9]+//g" <<<"$node")
    fi
    cat >"$dir/slurm.conf" <<CONF
# written by deploy/slurm/single-node-cluster.sh
ClusterName=modgait-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=${SLURMCTLD_PORT:-$(free_port)}
SlurmdPort=${SLURMD_PORT:-$(free_port)}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/slurmd-%n
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
MpiDefault=none
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# seconds between scancel's SIGTERM and its SIGKILL: the grace a worker has
KillWait=30
# no waiting on the scheduler's usual cadence: jobs start as soon as they fit
SchedulerParameters=sched_interval=1
MinJobAge=300
NodeName=$host NodeAddr=127.0.0.1 $node State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld -f "$SLURM_CONF"
    slurmd -f "$SLURM_CONF"
    for _ in $(seq 150); do
        if [[ "$(sinfo -h -N -o '%T' 2>/dev/null)" =~ ^idle ]]; then
            echo "cluster up: export SLURM_CONF=$SLURM_CONF"
            return 0
        fi
        sleep 0.2
    done
    echo "the node did not come up (logs in $dir):" >&2
    tail -5 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
    sinfo -N -l >&2 || true
    exit 1
}

case "$action" in
    start) start ;;
    stop) stop ;;
    *) usage ;;
esac
