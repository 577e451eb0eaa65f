#!/usr/bin/env bash
# End-to-end test of `drivesweep submit slurm` on a real Slurm.
#
#   tests/cluster/slurm_e2e.sh [PATH/TO/drivesweep]
#
# Uses the Slurm of this machine when `scontrol ping` answers; otherwise
# installs slurmctld, slurmd and munge from the distribution's packages
# (apt-get, as root), configures a one-node cluster on localhost with at
# least two CPUs, and starts it (and stops what it started at the end).
# Then:
#   1. runs a sweep of 48,000 runs in one process (the reference);
#   2. submits it as a job array of 6 tasks with a merge job depending on
#      it, waits (bounded), and checks that the merged runs table is the
#      reference, part for part, byte for byte, and that the Slurm job and
#      array task ids are in the shard manifests;
#   3. submits it again, cancels one task mid-run with scancel, checks that
#      the merge is refused and names the shard, resubmits that one index
#      (it resumes), merges, and checks the same equality.
# Exit 0 when all of that passed, 1 when anything failed. When Slurm is
# neither running nor installable (not root, no package registry), it
# prints a SKIPPED line and exits 0, unless DRIVESWEEP_E2E_REQUIRED=1,
# which turns the skip into a failure.
set -uo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
DRIVESWEEP="${1:-${DRIVESWEEP:-${CARGO_TARGET_DIR:-$repo/target}/release/drivesweep}}"
TIMEOUT_S="${DRIVESWEEP_E2E_TIMEOUT_S:-900}"
TASKS=6

say() { echo "slurm_e2e: $*"; }
fail() {
    echo "slurm_e2e: FAILED: $*" >&2
    dump_logs
    exit 1
}
skip() {
    echo "================================================================"
    echo "slurm_e2e: SKIPPED: $*"
    echo "slurm_e2e: SKIPPED: the Slurm end-to-end test did NOT run"
    echo "================================================================"
    if [ "${DRIVESWEEP_E2E_REQUIRED:-0}" = 1 ]; then
        echo "slurm_e2e: DRIVESWEEP_E2E_REQUIRED=1: a skip is a failure" >&2
        exit 1
    fi
    exit 0
}

[ -x "$DRIVESWEEP" ] || fail "no drivesweep binary at $DRIVESWEEP (cargo build --release first)"
DRIVESWEEP="$(cd "$(dirname "$DRIVESWEEP")" && pwd)/$(basename "$DRIVESWEEP")"

work="$(mktemp -d /tmp/drivesweep-slurm-e2e.XXXXXX)"
chmod 755 "$work"
started_pids=()
our_jobs=()

dump_logs() {
    [ -n "${work:-}" ] || return 0
    for f in "$work"/slurmctld.log "$work"/slurmd.log "$work"/shared*/slurm/logs/*; do
        [ -f "$f" ] || continue
        echo "---- $f (last 40 lines)" >&2
        tail -n 40 "$f" >&2
    done
}

cleanup() {
    for j in "${our_jobs[@]}"; do
        scancel "$j" 2>/dev/null || true
    done
    # Stop only the daemons this script started, by their pid.
    for pid in "${started_pids[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    if [ "${DRIVESWEEP_E2E_KEEP:-0}" = 1 ]; then
        say "kept $work"
    else
        rm -rf "$work"
    fi
}
trap cleanup EXIT

# --- Slurm: running already, or installed and started here ---------------

have_slurm_tools() {
    command -v sbatch >/dev/null && command -v scontrol >/dev/null &&
        command -v slurmctld >/dev/null && command -v slurmd >/dev/null &&
        command -v munged >/dev/null
}

if command -v scontrol >/dev/null && timeout 10 scontrol ping 2>/dev/null | grep -q "is UP"; then
    say "using the running Slurm: $(scontrol ping | head -n 1)"
else
    if ! have_slurm_tools; then
        if [ "$(id -u)" != 0 ]; then
            skip "Slurm is not installed and this is not root (cannot apt-get install slurmctld slurmd munge)"
        fi
        if ! command -v apt-get >/dev/null; then
            skip "Slurm is not installed and there is no apt-get on this machine"
        fi
        say "installing slurmctld slurmd slurm-client munge with apt-get"
        export DEBIAN_FRONTEND=noninteractive
        timeout 600 apt-get update -q >"$work/apt.log" 2>&1 || true
        if ! timeout 900 apt-get install -y -q --no-install-recommends \
            slurmctld slurmd slurm-client munge >>"$work/apt.log" 2>&1; then
            tail -n 20 "$work/apt.log"
            skip "apt-get could not install slurmctld slurmd munge (no package registry?)"
        fi
        have_slurm_tools || fail "apt-get succeeded but the Slurm programs are missing"
    fi

    say "configuring a one-node cluster on localhost"
    host="$(hostname -s)"
    cpus="$(nproc)"
    overrides=""
    if [ "$cpus" -lt 2 ]; then
        # The test wants two slots even on a one-CPU machine.
        cpus=2
        overrides="SlurmdParameters=config_overrides"
    fi
    mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /run/munge /var/log/munge /var/lib/munge
    if [ ! -s /etc/munge/munge.key ]; then
        mkdir -p /etc/munge
        if command -v mungekey >/dev/null; then
            mungekey --create --keyfile=/etc/munge/munge.key --force
        else
            dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 2>/dev/null
        fi
    fi
    chown -R munge:munge /etc/munge /run/munge /var/log/munge /var/lib/munge
    chmod 700 /etc/munge
    chmod 400 /etc/munge/munge.key
    if [ -e /etc/slurm/slurm.conf ] && ! grep -q "drivesweep slurm_e2e" /etc/slurm/slurm.conf; then
        cp /etc/slurm/slurm.conf "/etc/slurm/slurm.conf.before-drivesweep-e2e"
        say "saved the existing slurm.conf as /etc/slurm/slurm.conf.before-drivesweep-e2e"
    fi
    cat >/etc/slurm/slurm.conf <<EOF
# Written by drivesweep slurm_e2e: a one-node test cluster on localhost.
ClusterName=drivesweep-e2e
SlurmctldHost=$host(127.0.0.1)
AuthType=auth/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MinJobAge=3600
KillWait=5
$overrides
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=e2e Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

    if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
        runuser -u munge -- /usr/sbin/munged || fail "munged did not start"
        for _ in $(seq 50); do
            [ -s /run/munge/munged.pid ] && break
            sleep 0.1
        done
        started_pids+=("$(cat /run/munge/munged.pid)")
        munge -n | unmunge >/dev/null || fail "munge does not work"
    fi
    slurmctld -c || fail "slurmctld did not start"
    for _ in $(seq 100); do
        [ -s "$work/slurmctld.pid" ] && break
        sleep 0.1
    done
    started_pids+=("$(cat "$work/slurmctld.pid")")
    slurmd -c || fail "slurmd did not start"
    for _ in $(seq 100); do
        [ -s "$work/slurmd.pid" ] && break
        sleep 0.1
    done
    started_pids+=("$(cat "$work/slurmd.pid")")
    state=""
    for _ in $(seq 120); do
        state="$(sinfo -h -n "$host" -o %T 2>/dev/null | head -n 1)"
        case "$state" in
            idle*|mixed*|allocated*) break ;;
            down*|drain*) scontrol update nodename="$host" state=resume 2>/dev/null || true ;;
        esac
        sleep 0.5
    done
    case "$state" in
        idle*|mixed*|allocated*) ;;
        *) fail "node $host did not come up (state: ${state:-none})" ;;
    esac
    say "cluster up: $(sinfo -h -o '%P %D nodes, %c CPUs, %T')"
fi

# --- The sweep --------------------------------------------------------------

# 48,000 runs of 30 s; 750 parts of 64 runs; 6 tasks of 125 parts. Big
# enough that a task lasts a second or two on one CPU: a smaller shard can
# finish before scancel lands, and the cancel test needs it mid-run.
RUNS=48000
PARTS=750
cat >"$work/e2e.toml" <<'EOF'
name = "e2e"
description = "drivesweep Slurm end-to-end test"
duration_s = 30
[grid]
engine_torque_nm = { start = 20, stop = 200, count = 3000 }
gear = [1, 2, 3, 4]
clutch_band_rad_s = { start = 0.5, stop = 12, count = 4, scale = "log" }
[output]
chunk_runs = 64
EOF

say "reference: the whole sweep in one process"
"$DRIVESWEEP" run "$work/e2e.toml" --out "$work/single" --quiet ||
    fail "the one-process run failed (exit $?)"

deadline=$(( $(date +%s) + TIMEOUT_S ))

# Wait until no task of the given jobs is pending or running.
wait_jobs() {
    local j active
    while :; do
        active=""
        for j in "$@"; do
            if scontrol -o show job "$j" 2>/dev/null |
                grep -Eq 'JobState=(PENDING|RUNNING|CONFIGURING|COMPLETING|SUSPENDED|REQUEUED)'; then
                active="$j"
            fi
        done
        [ -z "$active" ] && return 0
        [ "$(date +%s)" -lt "$deadline" ] || fail "timed out after ${TIMEOUT_S}s waiting for job $active: $(squeue -h 2>&1 | head)"
        sleep 1
    done
}

# The state of every task of a job, one per line (COMPLETED, CANCELLED, ...).
job_states() {
    scontrol -o show job "$1" | grep -o 'JobState=[A-Z_]*' | sed 's/JobState=//'
}

# submit_and_parse OUT: `drivesweep submit slurm --submit`, setting
# array_job and merge_job from what it prints.
submit_sweep() {
    local out="$1" text
    text="$("$DRIVESWEEP" submit slurm "$work/e2e.toml" --tasks "$TASKS" --out "$out" \
        --cpus-per-task 1 --submit 2>&1)" || fail "drivesweep submit slurm failed: $text"
    echo "$text" | sed 's/^/    /'
    array_job="$(echo "$text" | sed -n 's/^submitted array job \([0-9]*\) .*/\1/p')"
    merge_job="$(echo "$text" | sed -n 's/.* merge job \([0-9]*\) .*/\1/p')"
    [ -n "$array_job" ] && [ -n "$merge_job" ] || fail "no job ids in: $text"
    our_jobs+=("$array_job" "$merge_job")
}

# same_table DIR: the runs table of DIR is the reference, part for part.
same_table() {
    local a b
    a="$(cd "$work/single/runs.parquet" && sha256sum part-*.parquet)"
    b="$(cd "$1/runs.parquet" && sha256sum part-*.parquet)" || fail "$1: no runs table"
    [ "$(echo "$a" | wc -l)" -eq "$PARTS" ] || fail "the reference has $(echo "$a" | wc -l) parts, not $PARTS"
    if [ "$a" != "$b" ]; then
        diff <(echo "$a") <(echo "$b") | head -n 20 >&2
        fail "$1: the merged runs table differs from the one-process run"
    fi
    grep -q '"partial": false' "$1/manifest.json" || fail "$1/manifest.json: not a complete table"
    grep -q "\"runs_present\": $RUNS" "$1/manifest.json" || fail "$1/manifest.json: not $RUNS runs"
    if python3 -c 'import pyarrow' 2>/dev/null; then
        # Read both as tables too: one row per run, and equal (NaN-aware).
        python3 - "$work/single/runs.parquet" "$1/runs.parquet" "$RUNS" <<'PY' || fail "$1: pyarrow reads different tables"
import sys
import pyarrow as pa
import pyarrow.dataset as ds
# Parts are named in run order, and the dataset reads them in that order.
a, b = (ds.dataset(p, format="parquet").to_table() for p in sys.argv[1:3])
runs = int(sys.argv[3])
assert a.num_rows == b.num_rows == runs, (a.num_rows, b.num_rows)
assert a["run_id"].to_pylist() == list(range(runs)), "run ids not 0..runs in order"
assert a.schema.equals(b.schema), "schemas differ"
for name in a.column_names:
    x, y = a[name].combine_chunks(), b[name].combine_chunks()
    if pa.types.is_floating(x.type):
        # Bit for bit, NaN included.
        x, y = x.view(pa.int64()), y.view(pa.int64())
    assert x.equals(y), name
print("slurm_e2e: pyarrow reads equal tables of", a.num_rows, "rows")
PY
    fi
}

# ids_in_manifests DIR JOB: every shard manifest records its Slurm job and
# array task id.
ids_in_manifests() {
    local k m task
    for k in $(seq 1 "$TASKS"); do
        m="$(printf '%s/shards/shard-%04d-of-%04d.json' "$1" "$k" "$TASKS")"
        [ -f "$m" ] || fail "$m: missing"
        task=$((k - 1))
        grep -q "\"SLURM_ARRAY_JOB_ID\": \"$2\"" "$m" || fail "$m: no SLURM_ARRAY_JOB_ID $2"
        grep -q "\"SLURM_ARRAY_TASK_ID\": \"$task\"" "$m" || fail "$m: no SLURM_ARRAY_TASK_ID $task"
        grep -q '"SLURM_JOB_ID": "[0-9]' "$m" || fail "$m: no SLURM_JOB_ID"
        grep -q '"complete": true' "$m" || fail "$m: the shard is not complete"
    done
}

# --- 1. The array and the merge ---------------------------------------------

say "submitting the sweep as an array of $TASKS tasks with a dependent merge"
submit_sweep "$work/shared"
wait_jobs "$array_job" "$merge_job"
states="$(job_states "$array_job" | sort | uniq -c | tr -s ' ' | tr '\n' ',')"
[ "$(job_states "$array_job" | grep -c '^COMPLETED$')" -eq "$TASKS" ] ||
    fail "array job $array_job: task states $states"
[ "$(job_states "$merge_job")" = COMPLETED ] || fail "merge job $merge_job: $(job_states "$merge_job")"
same_table "$work/shared"
ids_in_manifests "$work/shared" "$array_job"
say "PASS: array job $array_job ($TASKS tasks: $states) and merge job $merge_job: the merged table is the one-process table, byte for byte"

# --- 2. A task cancelled mid-run, resubmitted, resumed ----------------------

say "submitting again; task 2 is cancelled mid-run"
submit_sweep "$work/shared2"
victim="$(printf '%s/shards/shard-%04d-of-%04d.json' "$work/shared2" 3 "$TASKS")"
first_part=$(( (2 * PARTS) / TASKS ))
# Mid-run: the task is running, has started the shard and written a part of it.
while :; do
    [ "$(date +%s)" -lt "$deadline" ] || fail "timed out waiting for task 2 to start"
    if [ -f "$victim" ] && [ -n "$(ls "$work/shared2/runs.parquet/" 2>/dev/null |
        grep -E "^part-0*($first_part|$((first_part + 1))|$((first_part + 2)))\.parquet$")" ]; then
        break
    fi
    state="$(job_states "${array_job}_2" 2>/dev/null | head -n 1)"
    case "$state" in
        COMPLETED|FAILED|CANCELLED) fail "task 2 ended ($state) before it could be cancelled" ;;
    esac
    sleep 0.05
done
scancel "${array_job}_2" || fail "scancel ${array_job}_2"
say "cancelled task ${array_job}_2"
wait_jobs "$array_job" "$merge_job"
[ "$(job_states "${array_job}_2")" = CANCELLED ] || fail "task 2: $(job_states "${array_job}_2"), not CANCELLED"
grep -q '"complete": false' "$victim" || fail "$victim: the cancelled shard says it is complete"
[ ! -f "$work/shared2/manifest.json" ] || fail "a merge ran although task 2 was cancelled"
if merge_text="$("$DRIVESWEEP" merge "$work/shared2" 2>&1)"; then
    fail "merge of an incomplete set succeeded: $merge_text"
fi
echo "$merge_text" | grep -q "shard 3/$TASKS (did not finish): runs " ||
    fail "the refused merge does not name shard 3: $merge_text"
say "merge refuses the incomplete set: $(echo "$merge_text" | grep 'shard 3/')"

array_script="$(ls "$work/shared2/slurm/"*.array.sbatch)"
merge_script="$(ls "$work/shared2/slurm/"*.merge.sbatch)"
rerun="$(sbatch --parsable --array=2 "$array_script")" || fail "sbatch --array=2"
rerun="${rerun%%;*}"
remerge="$(sbatch --parsable --dependency=afterok:"$rerun" "$merge_script")" || fail "sbatch merge"
remerge="${remerge%%;*}"
our_jobs+=("$rerun" "$remerge")
say "resubmitted index 2 as job $rerun, merge as job $remerge"
wait_jobs "$rerun" "$remerge"
[ "$(job_states "$rerun")" = COMPLETED ] || fail "resubmitted task: $(job_states "$rerun")"
[ "$(job_states "$remerge")" = COMPLETED ] || fail "merge job $remerge: $(job_states "$remerge")"
same_table "$work/shared2"
grep -q "\"SLURM_ARRAY_JOB_ID\": \"$rerun\"" "$victim" || fail "$victim: no attempt of job $rerun"
grep -q "\"SLURM_ARRAY_JOB_ID\": \"$array_job\"" "$victim" || fail "$victim: the cancelled attempt is not on record"
grep -q '"complete": true' "$victim" || fail "$victim: not complete after the resume"
say "PASS: task ${array_job}_2 cancelled mid-run, rerun as job $rerun with --resume, merged by job $remerge: the same table, byte for byte"
say "all checks passed"
