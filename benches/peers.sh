#!/usr/bin/env bash
# drivesweep against the peers of ../shared/peers, in one sitting.
#
#   benches/peers.sh [PEERS_DIR]      (default: ../shared/peers)
#
# Copies the peers to a temporary folder (they write beside themselves),
# builds them and drivesweep, waits for a quiet machine, then times on 2
# threads, median of REPS (default 3) repetitions for the peers:
#   - the peers' best accurate configurations on W1 and W2: hand-written
#     Rust RK4 (dt 2.2 ms on W1, 60 µs on W2; target-cpu=native), diffsol
#     BDF 1e-6, and numba RK4 when numba is installed;
#   - `drivesweep run sweeps/bench-w1.toml --quiet` and bench-w2, the whole
#     process from start to the final tables on disk;
#   - drivesweep on W1 with 1 thread, for the thread-scaling ratio;
#   - two such 1-thread processes side by side: each one's serial part
#     (start-up, the syncs, the exit) overlaps the other's runs, while
#     they share the cores and the disk as two threads do, so their rate
#     over one's is the most the scaling ratio could reach if nothing in
#     a process were serial.
# and prints runs/s and drivesweep's ratio to the best peer. Peers measured
# on a subset of runs extrapolate as the peers' README says.
#
# drivesweep's processes last some 30 ms, the peers' seconds, and the
# machine's speed drifts within minutes. So drivesweep's four timings are
# taken in DS_REPS (default 21) rounds of W1, W2, W1 on 1 thread and the
# pair, one after the other, and each is the median over the rounds: the
# ratios between them then come from the same minutes.
set -euo pipefail
# EPOCHREALTIME and bc must agree on the decimal point.
export LC_ALL=C
repo="$(cd "$(dirname "$0")/.." && pwd)"
peers_src="${1:-$repo/../shared/peers}"
REPS="${REPS:-3}"
[ -d "$peers_src" ] || { echo "peers.sh: no peers folder at $peers_src" >&2; exit 2; }

work="$(mktemp -d /tmp/drivesweep-peers.XXXXXX)"
trap 'rm -rf "$work"' EXIT
cp -r "$peers_src" "$work/peers"
chmod -R u+w "$work/peers"
peers="$work/peers"

echo "== building drivesweep and the peers"
(cd "$repo" && cargo build --release -q)
target="$(cd "$repo" && cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')"
# Timed from a copy in the sitting's folder, as the peers run from binaries
# built there: on this VM, for some minutes, one copy of an executable ran
# W1 on 1 thread in 35.0 ms while a fresh copy of the same bytes took 26.0
# (medians of 20, alternated; `benches/alternate.sh` copies for that reason).
cp "$target/release/drivesweep" "$work/drivesweep"
ds="$work/drivesweep"
# Explicit target folders: a target-dir in the user's cargo config would
# otherwise put the peers' binaries elsewhere.
(cd "$peers/rust" && RUSTFLAGS="-C target-cpu=native" cargo build --release -q --target-dir target-native)
(cd "$peers/diffsol" && cargo build --release -q --target-dir target)
have_numba=0
python3 -c 'import numba' 2>/dev/null && have_numba=1

"$peers/wait_quiet.sh" 300
echo "== machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
echo "== started $(date -u +%FT%TZ), load $(cut -d' ' -f1-3 /proc/loadavg)"

export RAYON_NUM_THREADS=2 NUMBA_NUM_THREADS=2
: >"$work/peers.jsonl"
peer() { "$@" | tee -a "$work/peers.jsonl"; }
peer "$peers/rust/target-native/release/peers" rk4 W1 0.0022 1000 "$REPS"
peer "$peers/rust/target-native/release/peers" rk4 W2 6e-5 201 "$REPS"
peer "$peers/diffsol/target/release/diffsol_peer" bdf W1 1e-6 1e-6 1000 "$REPS"
peer "$peers/diffsol/target/release/diffsol_peer" bdf W2 1e-6 1e-6 1000 "$REPS"
if [ "$have_numba" = 1 ]; then
    (cd "$peers/numba" && peer python3 bench.py time W1 0.0022 1000 "$REPS")
    (cd "$peers/numba" && peer python3 bench.py time W2 6e-5 201 "$REPS")
else
    echo "(numba not installed: its RK4 is skipped; it matched the Rust RK4 in RESULTS.md)"
fi

# Whole-process wall time of one `drivesweep run FILE --quiet`, s.
ds_once() {
    local file="$1" threads="$2" t0 t1
    rm -rf "$work/out"
    # bash's own clock: a `date` is a process of its own, and the start-up
    # of the second (about a millisecond here) would count as drivesweep's.
    t0=$EPOCHREALTIME
    "$ds" run "$repo/sweeps/$file" --out "$work/out" --quiet --threads "$threads"
    t1=$EPOCHREALTIME
    echo "$t1 - $t0" | bc -l
}
# Wall time of two 1-thread W1 processes started together, s: the pair
# ends when the later one does.
ds_pair() {
    local t0 t1 first
    rm -rf "$work/out" "$work/out2"
    t0=$EPOCHREALTIME
    "$ds" run "$repo/sweeps/bench-w1.toml" --out "$work/out2" --quiet --threads 1 &
    first=$!
    "$ds" run "$repo/sweeps/bench-w1.toml" --out "$work/out" --quiet --threads 1
    wait "$first"
    t1=$EPOCHREALTIME
    echo "$t1 - $t0" | bc -l
}
runs_of() { "$ds" plan "$repo/sweeps/$1" | sed -n 's/^runs: *\([0-9]*\).*/\1/p' | head -n 1; }

DS_REPS="${DS_REPS:-21}"
: >"$work/ds.txt"
for i in $(seq "$DS_REPS"); do
    # Assigned on their own, so that a failed run stops the script (set -e).
    t="$(ds_once bench-w1.toml 2)"
    echo "w1 $t" >>"$work/ds.txt"
    t="$(ds_once bench-w2.toml 2)"
    echo "w2 $t" >>"$work/ds.txt"
    t="$(ds_once bench-w1.toml 1)"
    echo "w1_1t $t" >>"$work/ds.txt"
    t="$(ds_pair)"
    echo "w1_pair $t" >>"$work/ds.txt"
done
ds_median() {
    sed -n "s/^$1 //p" "$work/ds.txt" | sort -g | sed -n "$(((DS_REPS + 1) / 2))p"
}
w1_s="$(ds_median w1)"
w2_s="$(ds_median w2)"
w1_1t_s="$(ds_median w1_1t)"
w1_pair_s="$(ds_median w1_pair)"
n1="$(runs_of bench-w1.toml)"
n2="$(runs_of bench-w2.toml)"
echo "== ended $(date -u +%FT%TZ), load $(cut -d' ' -f1-3 /proc/loadavg)"

python3 - "$work/peers.jsonl" "$n1" "$w1_s" "$n2" "$w2_s" "$w1_1t_s" "$w1_pair_s" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip().startswith("{")]
n1, w1, n2, w2, w1_1t = int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
w1_pair = float(sys.argv[7])
ds = {"W1": n1 / w1, "W2": n2 / w2}
def ok(r):
    return r.get("within_1e-3_all3", r.get("within_1e3_all3", False))
print()
print("| workload | who | runs/s (2 threads) | within 1e-3 |")
print("|---|---|---|---|")
best = {}
for r in rows:
    wl = r["workload"]
    name = r.get("peer", "?") + (f" dt={r['dt']:g}" if "dt" in r else f" {r.get('rtol', '')}")
    print(f"| {wl} | {name} | {r['runs_per_s']:,.0f} | {'yes' if ok(r) else 'NO'} |")
    if ok(r) and r["runs_per_s"] > best.get(wl, (0, ""))[0]:
        best[wl] = (r["runs_per_s"], name)
for wl in ("W1", "W2"):
    print(f"| {wl} | drivesweep (whole process, all figures) | {ds[wl]:,.0f} | see tests |")
print()
for wl in ("W1", "W2"):
    if wl in best:
        print(f"{wl}: drivesweep {ds[wl]:,.0f} runs/s, best accurate peer {best[wl][1]} "
              f"{best[wl][0]:,.0f} runs/s: ratio {ds[wl] / best[wl][0]:.1f}x")
print(f"W2 rate / W1 rate: {ds['W2'] / ds['W1']:.2f}")
print(f"W1 2 threads / 1 thread: {w1_1t / w1:.2f}x  ({n1 / w1_1t:,.0f} runs/s on 1 thread)")
print(f"W1 two 1-thread processes side by side / one: {2 * w1_1t / w1_pair:.2f}x  "
      "(the most the line above could reach if nothing were serial)")
PY
