#!/usr/bin/env bash
# `analyze --jobs 2` against `--jobs 1` on eight one-hour files (rural, seeds 1…8, default
# layout; 10 variants): best and mean wall of N runs each, interleaved, and the ratios best
# against best and mean against mean (goal ≥ 1.8 both), for each binary given; also user+sys
# CPU, page faults and context switches of the last run (`/usr/bin/time`), and whether both
# runs' `--format json` outputs are equal. The files are read into the page cache before every
# timed run: on this VM other builds evict them (1.6 GB) between runs, and a cold start costs
# `--jobs 2` far more than `--jobs 1` (two readers at ~280 MB/s each outrun the disk's ~480 MB/s;
# cold two hour files: +0.8–1.5 s wall and 2× the sys time with `--jobs 2`, ~0 with `--jobs 1`),
# which was the "one slow round" of the ratio.
#
#   benches/jobs_scaling.sh BIN [BIN …]
#
# Environment: RUNS (default 5), DIR (default /tmp/perf/eight: the files, made with the first
# binary's `synth` if missing), LAYOUT (default: synth's; `live` for the daemon's).
set -euo pipefail
[ $# -ge 1 ] || { sed -n 2,11p "$0"; exit 2; }
RUNS=${RUNS:-5}; DIR=${DIR:-/tmp/perf/eight}; LAYOUT=${LAYOUT:-}
mkdir -p "$DIR"
for i in 1 2 3 4 5 6 7 8; do
  f="$DIR/h$i.mcap"
  [ -s "$f" ] || "$1" synth "$f" --road rural --seconds 3600 --seed "$i" \
    ${LAYOUT:+--layout "$LAYOUT"} >/dev/null 2>&1
done
T=$(mktemp); trap 'rm -f "$T" "$T".*' EXIT
declare -A w=() same=()
for ((r = 0; r < RUNS; r++)); do
  for b in "$@"; do
    for j in 1 2; do
      cat "$DIR"/h?.mcap >/dev/null
      /usr/bin/time -o "$T" -f "%e %U %S %R %c %w" "$b" analyze "$DIR"/h?.mcap --jobs $j \
        --format json >"$T.j$j" 2>/dev/null
      w[$b,$j]+="$(cut -d' ' -f1 "$T") "
      read -r _ us ss pf ic vc <"$T"
      last[$j]="user+sys $(awk "BEGIN{print $us + $ss}") s, $pf faults, $vc+$ic ctx switches"
    done
    cmp -s "$T.j1" "$T.j2" && same[$b]=${same[$b]:-equal} || same[$b]=DIFFERENT
  done
done
for b in "$@"; do
  echo "== $b ($RUNS runs each, outputs --jobs 1 vs 2: ${same[$b]})"
  echo "${w[$b,1]}|${w[$b,2]}" | awk -F'|' '{
    n = split($1, a, " "); split($2, c, " "); am = 1e9; cm = 1e9; as = 0; cs = 0
    for (i = 1; i <= n; i++) { if (a[i] < am) am = a[i]; if (c[i] < cm) cm = c[i]; as += a[i]; cs += c[i] }
    printf "  --jobs 1: best %.3f s, mean %.3f s   (%s)\n", am, as / n, $1
    printf "  --jobs 2: best %.3f s, mean %.3f s   (%s)\n", cm, cs / n, $2
    printf "  ratio: best/best %.3f, mean/mean %.3f\n", am / cm, (as / n) / (cs / n) }'
done
echo "last run of the last binary: --jobs 1 ${last[1]}; --jobs 2 ${last[2]}"
