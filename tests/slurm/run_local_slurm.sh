#!/usr/bin/env bash
# Prove the Slurm profile against a real Slurm: a one-node cluster on this
# host (Debian 12: Slurm 22.05, MUNGE, slurmdbd on MariaDB for sacct), a small
# sweep through `snakemake --executor slurm` (profiles/slurm), and sacct to
# check that every shard and the gather ran as a Slurm job on this node and
# completed.
#
#   sudo bash tests/slurm/run_local_slurm.sh          # or: make slurm-test
#
# Needs root (apt-get, daemons).  Everything the cluster writes lives in one
# private folder (SLURM_CONF, MUNGE socket and key, MariaDB datadir, spool,
# logs) on private ports, so no system config in /etc is touched and nothing is
# left running: every daemon started here is stopped by its PID on exit.
# Environment: PYTHON (default .venv/bin/python), KEEP=1 keeps the folder,
# SLURM_TEST_DIR (default: a new mktemp folder), BASE_PORT (default 16810).
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
PYTHON="${PYTHON:-$REPO/.venv/bin/python}"
VENV_BIN="$(dirname "$PYTHON")"
BASE_PORT="${BASE_PORT:-16810}"
T0=$(date +%s)
log() { printf '[slurm-test %3ds] %s\n' "$(( $(date +%s) - T0 ))" "$*"; }
die() { log "FAIL: $*"; exit 1; }

[ "$(id -u)" = 0 ] || die "run as root (apt-get and the Slurm daemons need it)"
[ -x "$PYTHON" ] || die "$PYTHON not found (make setup)"

# -- 1. packages ------------------------------------------------------------------
PKGS="slurmctld slurmd slurm-client slurmdbd munge mariadb-server"
if ! command -v slurmctld >/dev/null || ! command -v slurmdbd >/dev/null || ! command -v munged >/dev/null \
        || ! command -v mariadbd >/dev/null; then
    log "installing $PKGS"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    # a policy-rc.d that says no keeps the packages from starting their system services
    RCD_ADDED=0
    if [ ! -e /usr/sbin/policy-rc.d ]; then
        printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d && chmod +x /usr/sbin/policy-rc.d && RCD_ADDED=1
    fi
    apt-get install -y -qq --no-install-recommends $PKGS >/dev/null
    [ "$RCD_ADDED" = 1 ] && rm -f /usr/sbin/policy-rc.d
fi
log "$(slurmctld -V), $(munged -V 2>&1 | head -1), $(mariadbd --version | awk '{print $3}')"

# -- 2. private folder, stop-everything trap ---------------------------------------
D="${SLURM_TEST_DIR:-$(mktemp -d /tmp/orthosis-slurm.XXXXXX)}"
mkdir -p "$D"/{etc,munge,spool/ctld,spool/d,log,mysql,run,work}
chmod 700 "$D" "$D/munge"
PIDS=()
LINKED_CONF=0
cleanup() {
    local rc=$?
    # stop in reverse order of start, each by its PID, waiting up to 10 s for each
    for ((i=${#PIDS[@]}-1; i>=0; i--)); do
        kill "${PIDS[i]}" 2>/dev/null || continue
        for _ in $(seq 1 40); do kill -0 "${PIDS[i]}" 2>/dev/null || break; sleep 0.25; done
        kill -9 "${PIDS[i]}" 2>/dev/null || true
    done
    [ "$LINKED_CONF" = 1 ] && rm -f /etc/slurm/slurm.conf
    if [ $rc -ne 0 ]; then
        for f in "$D"/log/*.log; do [ -f "$f" ] && { echo "== $f"; tail -n 20 "$f"; }; done
    fi
    if [ "${KEEP:-0}" = 1 ] || [ $rc -ne 0 ]; then log "kept $D"; else rm -rf "$D"; fi
    log "done (exit $rc) in $(( $(date +%s) - T0 )) s"
}
trap cleanup EXIT
wait_for() {  # wait_for SECONDS WHAT CMD...: poll CMD (each try at most 5 s) until it succeeds
    local end=$(( $(date +%s) + $1 )) what=$2; shift 2
    until timeout 5 "$@" >/dev/null 2>&1; do
        [ "$(date +%s)" -lt "$end" ] || die "timed out waiting for $what"
        sleep 0.5
    done
}

HOST="$(hostname -s)"
CPUS="$(nproc)"
MEM_MB=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 8 / 10 ))   # leave 20 % to the host
export SLURM_CONF="$D/etc/slurm.conf"
DB_PORT=$((BASE_PORT + 0)); CTLD_PORT=$((BASE_PORT + 1)); SLURMD_PORT=$((BASE_PORT + 2)); DBD_PORT=$((BASE_PORT + 3))
DB_PASS="orthosis-ci-$$"

# -- 3. MUNGE (authentication between the Slurm daemons and commands) --------------
# Slurm 22.05's client commands (sacctmgr, sbatch) use MUNGE's default socket
# whatever AuthInfo says, so munged must listen there: reuse a running one, or
# start one with a fresh key of our own.
MUNGE_SOCK=/run/munge/munge.socket.2
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    log "using the running munged on $MUNGE_SOCK"
else
    mkdir -p /run/munge && chmod 755 /run/munge
    mungekey --create --keyfile="$D/munge/munge.key" --force >/dev/null
    chmod 400 "$D/munge/munge.key"
    munged --foreground --force --socket="$MUNGE_SOCK" --key-file="$D/munge/munge.key" \
        --pid-file="$D/run/munged.pid" --log-file="$D/log/munged.log" --seed-file="$D/munge/seed" \
        >"$D/log/munged.out" 2>&1 &
    PIDS+=($!)
    wait_for 10 munged test -S "$MUNGE_SOCK"
    munge -n | unmunge >/dev/null || die "munge round trip failed"
    log "munged up on $MUNGE_SOCK"
fi

# -- 4. MariaDB + slurmdbd (sacct reads job records from slurmdbd) -----------------
mariadb-install-db --user=root --datadir="$D/mysql" --auth-root-authentication-method=socket \
    --skip-test-db >"$D/log/mariadb-install.log" 2>&1 || die "mariadb-install-db failed"
mariadbd --user=root --datadir="$D/mysql" --socket="$D/run/mysql.sock" --port="$DB_PORT" \
    --bind-address=127.0.0.1 --pid-file="$D/run/mysqld.pid" --log-error="$D/log/mariadb.log" \
    --innodb-buffer-pool-size=64M --skip-log-bin &
PIDS+=($!)
wait_for 30 mariadb mariadb --socket="$D/run/mysql.sock" -e "SELECT 1"
mariadb --socket="$D/run/mysql.sock" <<SQL
CREATE USER 'slurm'@'localhost' IDENTIFIED BY '$DB_PASS';
CREATE USER 'slurm'@'127.0.0.1' IDENTIFIED BY '$DB_PASS';
GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost';
GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1';
SQL
log "mariadb up on port $DB_PORT"

cat > "$D/etc/slurmdbd.conf" <<EOF
AuthType=auth/munge
DbdHost=localhost
DbdPort=$DBD_PORT
SlurmUser=root
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$DB_PORT
StorageUser=slurm
StoragePass=$DB_PASS
StorageLoc=slurm_acct_db
LogFile=$D/log/slurmdbd.log
PidFile=$D/run/slurmdbd.pid
EOF
chmod 600 "$D/etc/slurmdbd.conf"

# One node with this host's cores and 80 % of its memory; no cgroups (containers
# often lack them): processes tracked through /proc, no task confinement.
cat > "$SLURM_CONF" <<EOF
ClusterName=orthosis_ci
SlurmctldHost=$HOST
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$D/spool/ctld
SlurmdSpoolDir=$D/spool/d
SlurmctldPidFile=$D/run/slurmctld.pid
SlurmdPidFile=$D/run/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
JobAcctGatherType=jobacct_gather/linux
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoragePort=$DBD_PORT
AccountingStoreFlags=job_comment
ReturnToService=2
MpiDefault=none
SchedulerType=sched/backfill
InactiveLimit=0
KillWait=10
MinJobAge=300
SlurmctldTimeout=60
SlurmdTimeout=60
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF

# The jobs' nested `srun` (snakemake-executor-plugin-slurm-jobstep) drops every
# SLURM_* variable, SLURM_CONF included, so the config must also be found at the
# default path: link it there for the duration of the test.
ETC_CONF=/etc/slurm/slurm.conf
if [ -e "$ETC_CONF" ] || [ -L "$ETC_CONF" ]; then
    case "$(readlink "$ETC_CONF" 2>/dev/null || true)" in
        /tmp/orthosis-slurm.*) [ -e "$ETC_CONF" ] && die "$ETC_CONF links to a running test cluster; stop it first"
                               rm -f "$ETC_CONF" ;;                     # left by an aborted run
        *) die "$ETC_CONF exists: this machine has a Slurm of its own; run the test in a clean container" ;;
    esac
fi
mkdir -p /etc/slurm && ln -s "$SLURM_CONF" "$ETC_CONF"
LINKED_CONF=1

slurmdbd -D >"$D/log/slurmdbd.out" 2>&1 &
PIDS+=($!)
wait_for 30 slurmdbd sacctmgr -n list cluster
sacctmgr -i add cluster orthosis_ci >/dev/null
sacctmgr -i add account orthosis_ci Cluster=orthosis_ci Description=ci Organization=ci >/dev/null
sacctmgr -i add user root Account=orthosis_ci DefaultAccount=orthosis_ci >/dev/null
log "slurmdbd up; cluster, account and user registered"

# -- 5. slurmctld + slurmd -----------------------------------------------------------
slurmctld -D -i >"$D/log/slurmctld.out" 2>&1 &
PIDS+=($!)
wait_for 30 slurmctld scontrol ping
slurmd -D >"$D/log/slurmd.out" 2>&1 &
PIDS+=($!)
wait_for 60 "node $HOST idle" sh -c "sinfo -h -N -o '%t' | grep -q '^idle'"
log "cluster up: $(sinfo -h -o '%P %D %c cpus %m MB %t')"

# -- 6. a small sweep through the Slurm executor -------------------------------------
W="$D/work"
# three cases in one invocation, as a case sheet runs them: each its own shards and gather
CASE_NAMES="sweep_demo sweep_demo_b sweep_demo_c"
for c in $CASE_NAMES; do
    mkdir -p "$W/results/$c"
    "$PYTHON" "$REPO/tests/slurm/synthetic_case.py" "$W/results/$c" >/dev/null
done
START="$(date +%Y-%m-%dT%H:%M:%S)"
log "snakemake --workflow-profile profiles/slurm (3 cases: 24 designs in 2 shards + gather each)"
# PYTHONPATH: the jobs import this checkout (also when the venv's editable install is stale)
( cd "$REPO" && PATH="$VENV_BIN:$PATH" PYTHONPATH="$REPO${PYTHONPATH:+:$PYTHONPATH}" \
    "$VENV_BIN/snakemake" -s tests/slurm/Snakefile --directory "$W" --configfile tests/slurm/config.yaml \
    --config "cases=[${CASE_NAMES// /,}]" --workflow-profile profiles/slurm --slurm-logdir "$W/slurm_logs" --slurm-keep-successful-logs \
    --slurm-init-seconds-before-status-checks 5 --latency-wait 5 ) >"$D/log/snakemake.log" 2>&1 \
    || { tail -n 40 "$D/log/snakemake.log"; die "snakemake failed"; }
for c in $CASE_NAMES; do
    for f in designs.csv selected.json violations.png filter_counts.png top_designs.png; do
        [ -s "$W/results/$c/sweep/$f" ] || die "missing output $c/sweep/$f"
    done
done
log "workflow finished; outputs present"

# -- 7. sacct: the jobs ran on this cluster and completed -----------------------------
# The plugin names every job after its run and puts "rule_<name>_wildcards_<...>" in the comment.
SACCT=""
for _ in $(seq 1 40); do
    SACCT="$(sacct -X -n -P -S "$START" -o JobIDRaw,State,ExitCode,NodeList,Account,Comment)"
    [ "$(printf '%s\n' "$SACCT" | grep -c 'sweep_')" -ge 9 ] && \
        ! printf '%s\n' "$SACCT" | grep 'sweep_' | grep -qvE '\|COMPLETED\|' && break
    sleep 0.5
done
printf '%s\n' "$SACCT" | sed 's/^/    sacct: /'
n_shard=$(printf '%s\n' "$SACCT" | grep -c 'rule_sweep_shard' || true)
n_gather=$(printf '%s\n' "$SACCT" | grep -c 'rule_sweep_gather' || true)
[ "$n_shard" -eq 6 ] || die "sacct shows $n_shard sweep_shard jobs; expected 6 (2 for each of 3 cases)"
[ "$n_gather" -eq 3 ] || die "sacct shows $n_gather sweep_gather jobs; expected 3 (one a case)"
bad=$(printf '%s\n' "$SACCT" | grep 'rule_sweep_' | awk -F'|' -v h="$HOST" '$2 != "COMPLETED" || $3 != "0:0" || $4 != h' || true)
[ -z "$bad" ] || die "jobs not COMPLETED with exit 0:0 on $HOST: $bad"
log "PASS: 3 cases: 6 shard jobs and 3 gather jobs COMPLETED (exit 0:0) on $HOST, per sacct"
