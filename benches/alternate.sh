#!/usr/bin/env bash
# Two or more drivesweep executables on one sweep, alternated process by
# process, so that each sees the same minutes of a machine whose speed
# drifts; prints the minimum, first quartile and median wall time.
#
#   benches/alternate.sh SWEEP THREADS ROUNDS BIN [BIN ...]
#   benches/alternate.sh sweeps/bench-w1.toml 2 40 old/drivesweep target/release/drivesweep
#
# Each process is a whole `drivesweep run SWEEP --quiet`, from start to the
# final tables on disk, into a fresh folder; timed with bash's own clock.
set -euo pipefail
export LC_ALL=C
[ $# -ge 4 ] || { sed -n '2,9p' "$0" >&2; exit 2; }
sweep="$1" threads="$2" rounds="$3"
shift 3
work="$(mktemp -d /tmp/drivesweep-alternate.XXXXXX)"
trap 'rm -rf "$work"' EXIT
# Each executable runs from a copy made here, so that all of them run from
# page-cache pages written in the same minute: on this VM one copy of an
# executable ran W1 on 1 thread in 35.0 ms while a fresh copy of the same
# bytes took 26.0 (medians of 20, alternated), for some minutes.
bins=()
for ((b = 1; b <= $#; b++)); do
    cp "${!b}" "$work/bin.$b"
    bins+=("$work/bin.$b")
done
for ((r = 0; r < rounds; r++)); do
    for ((b = 1; b <= $#; b++)); do
        rm -rf "$work/out"
        t0=$EPOCHREALTIME
        "${bins[b - 1]}" run "$sweep" --quiet --threads "$threads" --out "$work/out"
        t1=$EPOCHREALTIME
        echo "($t1 - $t0) * 1000" | bc -l >>"$work/times.$b"
    done
done
for ((b = 1; b <= $#; b++)); do
    sort -n "$work/times.$b" | awk -v name="${!b}" '{ t[NR] = $1 }
        END { printf "%-40s min %6.2f  q1 %6.2f  median %6.2f ms  (%d)\n",
              name, t[1], t[int(NR / 4) + 1], t[int((NR + 1) / 2)], NR }'
done
