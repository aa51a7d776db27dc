#!/usr/bin/env bash
# One-hour `analyze`, 10 variants (the default grid), one core (`taskset -c 1`), both layouts:
# synth's default (full samples, lz4) and `--layout live` (the daemon's: lean samples, zstd).
# Prints best and mean of N runs (wall and user CPU, s; real-time factor of the best wall) of
# each binary, runs interleaved (A B A B …) so drift hits every binary alike, and the md5 of
# each binary's `--format json` output (equal md5s: equal results).
#
#   benches/hour.sh BIN [BIN …]          e.g.
#   benches/hour.sh /work/baseline/springride-main target/x86_64-unknown-linux-gnu/release/springride
#
# Environment: RUNS (default 3), CPU (default 1), DIR (default /tmp/perf: the hour files, made
# with the first binary's `synth --road rural --seconds 3600 --seed 9` if missing).
set -euo pipefail
[ $# -ge 1 ] || { sed -n 2,12p "$0"; exit 2; }
RUNS=${RUNS:-3}; CPU=${CPU:-1}; DIR=${DIR:-/tmp/perf}
mkdir -p "$DIR"
make() { # file, extra synth args
  [ -s "$DIR/$1" ] || "$BIN0" synth "$DIR/$1" --road rural --seconds 3600 --seed 9 "${@:2}" >/dev/null 2>&1
}
BIN0=$1
make hour.mcap
make hour-live.mcap --layout live
T=$(mktemp); trap 'rm -f "$T"' EXIT
for f in hour.mcap hour-live.mcap; do
  declare -A wall=() user=() sum=()
  for ((r = 0; r < RUNS; r++)); do
    for b in "$@"; do
      cat "$DIR/$f" >/dev/null # into the page cache (other builds evict it between runs)
      /usr/bin/time -o "$T" -f "%e %U" taskset -c "$CPU" "$b" analyze "$DIR/$f" --jobs 1 \
        --format json >"$T.json" 2>/dev/null
      wall[$b]+="$(cut -d' ' -f1 "$T") "; user[$b]+="$(cut -d' ' -f2 "$T") "
      sum[$b]=$(md5sum <"$T.json" | cut -c1-12)
    done
  done
  rm -f "$T.json"
  echo "== $f ($RUNS runs, taskset -c $CPU)"
  printf '%-60s %8s %8s %8s %8s %8s  %s\n' binary wall_min wall_avg user_min user_avg x_rt md5
  for b in "$@"; do
    echo "${wall[$b]}|${user[$b]}" | awk -v b="$b" -v s="${sum[$b]}" -F'|' '{
      n = split($1, w, " "); split($2, u, " "); wm = 1e9; um = 1e9; ws = 0; us = 0
      for (i = 1; i <= n; i++) { if (w[i] < wm) wm = w[i]; if (u[i] < um) um = u[i]; ws += w[i]; us += u[i] }
      printf "%-60s %8.3f %8.3f %8.3f %8.3f %8.0f  %s\n", b, wm, ws / n, um, us / n, 3600 / wm, s }'
  done
  unset wall user sum
done
