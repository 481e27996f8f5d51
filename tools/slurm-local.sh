#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests of `grainlogic
# slurm` (tests/slurm.rs).
#
#   tools/slurm-local.sh start   install Slurm and munge from Debian's
#                                packages when missing, write a cluster of
#                                this machine alone into $GRAINLOGIC_SLURM_DIR
#                                (default /tmp/grainlogic-slurm), start
#                                munged, slurmctld and slurmd, and wait until
#                                the node is idle
#   tools/slurm-local.sh stop    stop the daemons it started (their PIDs are
#                                recorded in the folder), and only those
#   tools/slurm-local.sh env     print the line that points Slurm's commands
#                                at this cluster (export SLURM_CONF=...)
#
# No systemd is needed: the daemons run in the foreground under this
# script's control. There is no accounting daemon (sacct does not work);
# finished jobs are logged by jobcomp/filetxt.
set -euo pipefail

DIR="${GRAINLOGIC_SLURM_DIR:-/tmp/grainlogic-slurm}"
CONF="$DIR/slurm.conf"
PIDS="$DIR/pids"

# Whether PID is a live process (a zombie is not: an exited daemon can
# linger as one for a moment).
alive() {
    local stat
    stat="$(cat "/proc/$1/stat" 2> /dev/null)" || return 1
    stat="${stat##*) }"
    [ "${stat%% *}" != Z ]
}

stop() {
    [ -f "$PIDS" ] || { echo "slurm-local: not started here ($PIDS missing)"; return 0; }
    while read -r name pid; do
        if alive "$pid"; then
            kill "$pid" 2> /dev/null || true
        fi
    done < "$PIDS"
    for _ in $(seq 100); do
        local left=0
        while read -r name pid; do
            if alive "$pid"; then left=1; fi
        done < "$PIDS"
        [ "$left" = 0 ] && break
        sleep 0.1
    done
    while read -r name pid; do
        if alive "$pid"; then
            echo "slurm-local: $name ($pid) did not stop; killing it" >&2
            kill -9 "$pid" 2> /dev/null || true
        fi
    done < "$PIDS"
    rm -f "$PIDS"
    echo "slurm-local: stopped"
}

start() {
    if [ -f "$PIDS" ]; then
        echo "slurm-local: already started ($PIDS); stopping that one first" >&2
        stop
    fi
    if ! command -v slurmctld > /dev/null || ! command -v slurmd > /dev/null || ! command -v sbatch > /dev/null \
        || ! command -v munged > /dev/null; then
        echo "slurm-local: installing slurmctld, slurmd, slurm-client and munge"
        local sudo=""
        [ "$(id -u)" = 0 ] || sudo=sudo
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq slurmctld slurmd slurm-client munge > /dev/null
    fi
    mkdir -p "$DIR/state" "$DIR/spool" "$DIR/log" "$DIR/munge"
    chmod 711 "$DIR/munge"
    local host cpus mem user
    host="$(hostname -s)"
    # This machine's CPUs and memory as slurmd sees them.
    read -r cpus mem < <(slurmd -C | awk '/^NodeName/ {
        for (i = 1; i <= NF; i++) { split($i, kv, "="); v[kv[1]] = kv[2] }
        print v["CPUs"], v["RealMemory"] }')
    user="$(id -un)"
    cat > "$CONF" << EOF
# A one-node cluster for grainlogic's tests (tools/slurm-local.sh).
ClusterName=grainlogic-local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=$user
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$DIR/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
# Schedule on every job's end, not on a timer: short test tasks otherwise
# wait about 3 s each for the next scheduling pass.
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0,default_queue_depth=1000
JobCompType=jobcomp/filetxt
JobCompLoc=$DIR/log/jobcomp.txt
AccountingStorageType=accounting_storage/none
DependencyParameters=kill_invalid_depend
ReturnToService=2
MaxArraySize=100001
MaxJobCount=200000
MinJobAge=30
MpiDefault=none
SwitchType=switch/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    : > "$PIDS"
    # munged: a key of our own, its socket in our folder.
    if [ ! -f "$DIR/munge/munge.key" ]; then
        dd if=/dev/urandom of="$DIR/munge/munge.key" bs=1024 count=1 status=none
        chmod 400 "$DIR/munge/munge.key"
    fi
    munged --foreground --force --key-file="$DIR/munge/munge.key" --socket="$DIR/munge/munge.socket" \
        --pid-file="$DIR/munge/munged.pid" --log-file="$DIR/log/munged.log" --seed-file="$DIR/munge/seed" > "$DIR/log/munged.out" 2>&1 &
    echo "munged $!" >> "$PIDS"
    for _ in $(seq 50); do [ -S "$DIR/munge/munge.socket" ] && break; sleep 0.1; done
    export SLURM_CONF="$CONF"
    slurmctld -D -f "$CONF" > "$DIR/log/slurmctld.out" 2>&1 &
    echo "slurmctld $!" >> "$PIDS"
    slurmd -D -f "$CONF" > "$DIR/log/slurmd.out" 2>&1 &
    echo "slurmd $!" >> "$PIDS"
    local t0=$SECONDS
    until sinfo -h -o %t 2> /dev/null | grep -qx idle; do
        while read -r name pid; do
            if ! alive "$pid"; then
                echo "slurm-local: $name exited; its log:" >&2
                tail -n 20 "$DIR/log/$name.log" "$DIR/log/$name.out" >&2 2> /dev/null || true
                stop
                exit 1
            fi
        done < "$PIDS"
        if [ $((SECONDS - t0)) -gt 60 ]; then
            echo "slurm-local: the node is not idle after 60 s: $(sinfo -h 2>&1)" >&2
            stop
            exit 1
        fi
        sleep 0.2
    done
    echo "slurm-local: node $host ($cpus CPUs) idle in $((SECONDS - t0)) s; export SLURM_CONF=$CONF"
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    env) echo "export SLURM_CONF=$CONF" ;;
    *)
        echo "usage: $0 start|stop|env" >&2
        exit 2
        ;;
esac
