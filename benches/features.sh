#!/usr/bin/env bash
# The cost of the load-data QA and the load spectra (issue 26's budget: QA + spectra on at most
# +10 % over both off; issue 28: with a 20-section route at 10 Hz GPS, +15 %), side by side:
# the one-hour `analyze --jobs 1` (10 variants) on `taskset -c 1`, wall and user seconds.
#
#   benches/features.sh [-n ROUNDS] [-d DIR] BIN [BIN…]
#       ROUNDS: rounds (default 5); DIR: work files (default /tmp/springride-features; the
#       older `features.sh BIN DIR` form still works)
#
# Makes in DIR, if missing: the one-hour file (`synth --road rural --seconds 3600 --seed 9`, the
# benchmarks' input, GPS and speed at 10 Hz), a 20 km square loop for `synth --track` with the
# same hour driven on it, and a route of 20 sections of 1 km along that loop (GeoJSON, as
# fixtures/route/route.geojson). The cases: all off (`--qa off`, no spectra), QA only (`--qa
# report`, the default), spectra only (`--qa off --spectra`), both, and the route with both.
# A build older than `--qa off` (main before 2026-12-24) cannot turn QA off: there "all off"
# and "QA only" are the same run (QA `report` runs always), said so above its table.
#
# On a shared machine one run says little: each round runs every case of every binary once,
# interleaved (binary inside case, the binaries' order alternating by round), so that a load
# change hits all alike; the table gives per case the min and the median over the rounds of
# wall and user seconds, and the ratio of the mins and of the medians (user) to all off. The
# load average before and after is printed.
set -euo pipefail
ROUNDS=5
DIR=/tmp/springride-features
while getopts "n:d:" o; do
  case $o in
    n) ROUNDS=$OPTARG ;;
    d) DIR=$OPTARG ;;
    *) exit 2 ;;
  esac
done
shift $((OPTIND - 1))
[ $# -ge 1 ] || { echo "usage: $0 [-n ROUNDS] [-d DIR] BIN [BIN…]" >&2; exit 2; }
BINS=()
for b in "$@"; do
  # A directory (the old `features.sh BIN DIR` form): the work files.
  if [ -d "$b" ]; then DIR=$b; else BINS+=("$(realpath "$b")"); fi
done
BIN=${BINS[0]}
mkdir -p "$DIR"
cd "$DIR"
[ -s hour.mcap ] || "$BIN" synth --road rural --seconds 3600 --seed 9 hour.mcap >/dev/null 2>&1
if [ ! -s route20.geojson ]; then
  python3 - <<'EOF'
import json, math
# A 5 km x 5 km square loop (20 km) in local east/north metres around a made-up origin,
# WGS 84 degrees on the haversine's sphere; the route: 20 sections of 1 km along it.
R, LAT0, LON0 = 6371008.8, 52.25, 10.60
def deg(e, n):
    return [LON0 + math.degrees(e / (R * math.cos(math.radians(LAT0)))), LAT0 + math.degrees(n / R)]
side, step = 5000.0, 250.0
pts = []
for k in range(4):
    for i in range(int(side / step)):
        d = i * step
        pts.append([(d, 0.0), (side, d), (side - d, side), (0.0, side - d)][k])
pts.append(pts[0])
coords = [deg(*p) for p in pts]
track = {"type": "FeatureCollection", "features": [{"type": "Feature",
         "properties": {"name": "loop 20 km", "road": "rural"},
         "geometry": {"type": "LineString", "coordinates": coords}}]}
json.dump(track, open("track20.geojson", "w"))
per = 4  # 4 steps of 250 m = 1 km per section
feats = [{"type": "Feature",
          "properties": {"name": f"s{i:02d}", "label": ["pave", "gravel"][i % 2], "width_m": 10},
          "geometry": {"type": "LineString", "coordinates": coords[i * per:(i + 1) * per + 1]}}
         for i in range(20)]
json.dump({"type": "FeatureCollection", "features": feats}, open("route20.geojson", "w"))
EOF
fi
[ -s hour_route.mcap ] || "$BIN" synth --road rural --seconds 3600 --seed 9 \
  --track track20.geojson hour_route.mcap >/dev/null 2>&1

cases=(
  "all off|hour.mcap|--qa off"
  "QA only|hour.mcap|"
  "spectra only|hour.mcap|--qa off --spectra"
  "QA + spectra|hour.mcap|--spectra"
  "route 20 sections + QA + spectra|hour_route.mcap|--route route20.geojson --spectra"
)
# Per binary: without `--qa off`, drop it (QA `report` then runs in every case).
declare -A no_qa_off
for b in "${BINS[@]}"; do
  if ! "$b" analyze --help 2>/dev/null | grep -A4 -e "--qa <" | grep -q "possible values:.*off"; then
    no_qa_off[$b]=1
  fi
done
# times[bin|case] = "wall user" lines, one per round.
declare -A times
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for ((r = 0; r < ROUNDS; r++)); do
  for c in "${cases[@]}"; do
    IFS='|' read -r name file extra <<<"$c"
    order=("${BINS[@]}")
    if ((r % 2 == 1)); then
      order=()
      for ((i = ${#BINS[@]} - 1; i >= 0; i--)); do order+=("${BINS[$i]}"); done
    fi
    for b in "${order[@]}"; do
      flags=$extra
      [ -z "${no_qa_off[$b]:-}" ] || flags=${flags//--qa off/}
      # shellcheck disable=SC2086 # $flags: flags, split on purpose
      /usr/bin/time -o time.txt -f "%e %U" taskset -c 1 "$b" analyze "$file" $flags \
        --jobs 1 --format json >/dev/null 2>&1
      times["$b|$name"]+="$(cat time.txt)"$'\n'
    done
  done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
# min and median of column $1 of the lines on stdin.
minmed() { awk -v c="$1" '{print $c}' | sort -g | awk '{v[NR]=$1} END{m=(NR%2)?v[(NR+1)/2]:(v[NR/2]+v[NR/2+1])/2; printf "%.3f %.3f", v[1], m}'; }
for b in "${BINS[@]}"; do
  echo
  echo "$b ($ROUNDS rounds)"
  [ -z "${no_qa_off[$b]:-}" ] || echo "(no --qa off in this build: QA report runs in every case)"
  read -r base_min base_med <<<"$(printf '%s' "${times["$b|all off"]}" | minmed 2)"
  printf '%-34s %15s %15s %17s\n' case "wall min/med" "user min/med" "user/off min/med"
  for c in "${cases[@]}"; do
    IFS='|' read -r name _ _ <<<"$c"
    read -r wmin wmed <<<"$(printf '%s' "${times["$b|$name"]}" | minmed 1)"
    read -r umin umed <<<"$(printf '%s' "${times["$b|$name"]}" | minmed 2)"
    printf '%-34s %7s %7s %7s %7s %8s %8s\n' "$name" "$wmin" "$wmed" "$umin" "$umed" \
      "$(awk "BEGIN{printf \"%.3f\", $umin / $base_min}")" \
      "$(awk "BEGIN{printf \"%.3f\", $umed / $base_med}")"
  done
done
