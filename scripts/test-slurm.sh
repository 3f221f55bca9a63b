#!/usr/bin/env bash
# The render farm on a real Slurm: a one-node cluster on localhost (munged, slurmctld,
# slurmd started here, stopped by pid), a 4-piece array job plus its merge submitted with
# `ember farm slurm --submit`, one task requeued with `scontrol requeue` after its first
# checkpoint; the merged image must equal a one-process render bit for bit.
#
# Needs root and Debian's slurm-wlm and munge (installed here if missing). Everything
# (munge key and socket, slurm.conf, state, spool, logs, the farm folder) lives in one
# temporary folder, removed at the end; nothing under /etc is used or changed. Adapted from
# ../shared/docs/slurm-single-node.sh (see slurm-single-node.md there for the why of the
# configuration lines). EMBER=path picks the binary (default: target/debug/ember, built
# if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
T0=$EPOCHREALTIME
NODE=${SLURM_CI_NODE:-$(hostname -s 2>/dev/null || uname -n)}
CTLD_PORT=${SLURMCTLD_PORT:-6817}
SLURMD_PORT=${SLURMD_PORT:-6818}

log()  { printf '[slurm-test %6.1fs] %s\n' "$(elapsed)" "$*"; }
elapsed() { awk -v a="$T0" -v b="$EPOCHREALTIME" 'BEGIN{printf "%.1f", b-a}'; }
fail() { log "FAIL: $*"; exit 1; }

[ "$(id -u)" = 0 ] || { echo "test-slurm.sh: run as root (SlurmUser=root)" >&2; exit 2; }
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    log "installing slurm-wlm and munge"
    apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
fi
EMBER=${EMBER:-$ROOT/target/debug/ember}
[ -x "$EMBER" ] || cargo build -q --bin ember
EMBER=$(readlink -f "$EMBER")

TMP=$(mktemp -d "${TMPDIR:-/tmp}/ember-slurm.XXXXXX")
chmod 755 "$TMP"   # munged wants world-searchable ancestors of its socket
M=$TMP/munge S=$TMP/slurm W=$TMP/work
mkdir -p "$M" "$S"/{state,spool,log,run} "$W"
chmod 755 "$M"

alive() { local st; st=$(cat "/proc/$1/stat" 2>/dev/null) || return 1; st=${st##*) }; [[ ${st%% *} != Z ]]; }
DAEMONS=()
stop_pid() {
    local name=$1 pid=$2 i
    alive "$pid" || { wait "$pid" 2>/dev/null || true; return 0; }
    kill -TERM "$pid" 2>/dev/null || true
    for i in $(seq 1 50); do alive "$pid" || break; sleep 0.2; done
    if alive "$pid"; then kill -KILL "$pid" 2>/dev/null || true; fi
    wait "$pid" 2>/dev/null || true
    log "stopped $name (pid $pid)"
}
cleanup() {
    local rc=$? i ids
    set +e
    trap - EXIT INT TERM
    if [ -n "${CTLD_PID:-}" ] && alive "$CTLD_PID"; then
        ids=$(squeue -h -o %A 2>/dev/null | sort -u | tr '\n' ' ')
        if [ -n "${ids// /}" ]; then
            log "cancelling leftover jobs: $ids"
            scancel $ids
            for i in $(seq 1 100); do [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break; sleep 0.2; done
        fi
    fi
    for ((i=${#DAEMONS[@]}-1; i>=0; i--)); do stop_pid "${DAEMONS[i]%%:*}" "${DAEMONS[i]##*:}"; done
    if [ "$rc" != 0 ]; then
        for f in "$S"/log/*.log "$W"/farm/logs/*.out; do [ -f "$f" ] && { echo "== $f"; tail -n 20 "$f"; }; done
    fi
    cd /
    rm -rf "$TMP"
    log "exit $rc, total $(elapsed) s"
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

wait_until() { # wait_until TIMEOUT_S DESCRIPTION COMMAND...
    local timeout=$1 what=$2; shift 2
    local deadline=$((SECONDS + timeout))
    until "$@"; do
        ((SECONDS < deadline)) || fail "timed out after ${timeout}s waiting for: $what"
        sleep 0.2
    done
}

# ---------------------------------------------------------------- cluster
mungekey --create --keyfile="$M/munge.key" >/dev/null 2>&1 \
    || dd if=/dev/urandom of="$M/munge.key" bs=1 count=1024 status=none
chmod 600 "$M/munge.key"
munged --foreground --socket="$M/munge.socket" --key-file="$M/munge.key" \
    --pid-file="$M/munged.pid" --seed-file="$M/munged.seed" --log-file="$M/munged.log" \
    >"$M/munged.out" 2>&1 &
DAEMONS+=("munged:$!")
munge_ok() { munge -S "$M/munge.socket" -n 2>/dev/null | unmunge -S "$M/munge.socket" >/dev/null 2>&1; }
wait_until 10 "munged" munge_ok

HW=$(slurmd -C | head -n 1 | sed 's/^NodeName=[^ ]* //')
cat >"$S/slurm.conf" <<CONF
ClusterName=ember-ci
SlurmctldHost=localhost
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$M/munge.socket,cred_expire=5
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$S/state
SlurmdSpoolDir=$S/spool
SlurmctldPidFile=$S/run/slurmctld.pid
SlurmdPidFile=$S/run/slurmd.pid
SlurmctldLogFile=$S/log/slurmctld.log
SlurmdLogFile=$S/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MailProg=/bin/true
ReturnToService=2
KillWait=5
MinJobAge=600
SchedulerParameters=sched_interval=2,bf_interval=1
DependencyParameters=kill_invalid_depend
NodeName=$NODE NodeAddr=127.0.0.1 $HW State=UNKNOWN
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
CONF
echo "CgroupPlugin=cgroup/v1" >"$S/cgroup.conf"
export SLURM_CONF=$S/slurm.conf

slurmctld -D >"$S/log/slurmctld.out" 2>&1 &
CTLD_PID=$!; DAEMONS+=("slurmctld:$CTLD_PID")
ctld_up() { alive "$CTLD_PID" || fail "slurmctld exited"; scontrol ping 2>/dev/null | grep -q 'is UP'; }
wait_until 30 "slurmctld" ctld_up
slurmd -D -N "$NODE" >"$S/log/slurmd.out" 2>&1 &
SLURMD_PID=$!; DAEMONS+=("slurmd:$SLURMD_PID")
node_idle() {
    alive "$SLURMD_PID" || fail "slurmd exited"
    local st; st=$(sinfo -h -n "$NODE" -o %T 2>/dev/null) || return 1
    case $st in idle) return 0 ;; *drain*|*inval*|down*) fail "node $NODE is $st" ;; esac
    return 1
}
wait_until 30 "node $NODE idle" node_idle
log "cluster up: munged ${DAEMONS[0]##*:}, slurmctld $CTLD_PID, slurmd $SLURMD_PID, node $NODE idle"

# ---------------------------------------------------------------- the farm
SCENE=$ROOT/scenes/cornell-box.toml
# Each piece must run for several passes (the renderer aims for passes of 0.5 s) so that
# it writes a checkpoint (every 0.5 s, after a pass) well before it ends: 256 spp of
# 128x128 per piece, about 8 s on one thread here and still over 2 s on a CPU three times
# faster. (At 16 spp per piece a quiet machine finished each piece in two passes, without
# a checkpoint to requeue from.)
RES=128x128 SPP=1024 PIECES=4
cd "$W"
"$EMBER" farm slurm "$SCENE" --pieces $PIECES --spp $SPP --res $RES --checkpoint 0.5 \
    --cpus-per-task 1 --time 10 -o "$W/farm" --submit | tee submit.out
ARR=$(sed -n 's/^submitted array job \([0-9]*\) .*/\1/p' submit.out)
MERGE=$(sed -n 's/.* and merge job \([0-9]*\) .*/\1/p' submit.out)
[ -n "$ARR" ] && [ -n "$MERGE" ] || fail "no job ids in: $(cat submit.out)"
log "array job $ARR ($PIECES pieces), merge job $MERGE"

# Requeue task 1 once it has written its first checkpoint (while it still runs).
CK=$W/farm/pieces/piece-0001.checkpoint.exr
task_running() { [ "$(scontrol -o show job "${ARR}_1" 2>/dev/null | tr ' ' '\n' | sed -n 's/^JobState=//p')" = RUNNING ]; }
checkpointed() { [ -f "$CK" ] && [ ! -f "${CK%.checkpoint.exr}.exr" ] && task_running; }
wait_until 60 "task ${ARR}_1's first checkpoint" checkpointed
scontrol requeue "${ARR}_1"
log "requeued task ${ARR}_1 after its first checkpoint"

TERMINAL='^(COMPLETED|FAILED|CANCELLED|TIMEOUT|NODE_FAIL|PREEMPTED|BOOT_FAIL|DEADLINE|OUT_OF_MEMORY)$'
jobs_done() {
    local states; states=$(squeue -h -t all --jobs="$1" -o %T 2>/dev/null) || return 1
    [ -n "$states" ] && ! grep -qvE "$TERMINAL" <<<"$states"
}
wait_until 120 "array $ARR and merge $MERGE" jobs_done "$ARR,$MERGE"
scontrol -o show job "$ARR" | awk '{ for (i=1;i<=NF;i++) { split($i,kv,"=");
    if (kv[1]=="JobId") id=kv[2]; else if (kv[1]=="ArrayTaskId") a=kv[2];
    else if (kv[1]=="JobState") s=kv[2]; else if (kv[1]=="ExitCode") e=kv[2];
    else if (kv[1]=="Restarts") r=kv[2]; } print "  task", a, "job", id, s, "exit", e, "restarts", r }' | sort -k2n
grep -h "resuming from\|terminated" "$W"/farm/logs/task-*.out | sed 's/^/  log: /'
restarts=$(scontrol -o show job "${ARR}_1" | tr ' ' '\n' | sed -n 's/^Restarts=//p')
[ "$restarts" = 1 ] || fail "task ${ARR}_1 was not requeued (Restarts=$restarts)"
grep -q "terminated: checkpoint at sample" "$W/farm/logs/task-1.out" || fail "task 1 wrote no checkpoint on SIGTERM"
grep -q "resuming from" "$W/farm/logs/task-1.out" || fail "task 1 did not resume from its checkpoint"
[ "$(scontrol -o show job "$MERGE" | tr ' ' '\n' | sed -n 's/^JobState=//p')" = COMPLETED ] \
    || fail "merge job $MERGE: $(cat "$W/farm/logs/merge.out")"
sed 's/^/  merge: /' "$W/farm/logs/merge.out"
"$EMBER" farm status "$W/farm" | sed 's/^/  status: /'

# ---------------------------------------------------------------- equality
"$EMBER" render "$SCENE" --spp $SPP --res $RES -q -o "$W/one.exr" 2>/dev/null
"$EMBER" diff --exact "$W/farm/image.exr" "$W/one.exr" | sed 's/^/  equality: /' \
    || fail "the merged image differs from the one-process render"
log "PASS: $PIECES pieces, task 1 requeued and resumed, merged image equals the one-process render at $SPP spp bit for bit"
