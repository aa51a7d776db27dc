#!/usr/bin/env bash
# The cost of the load-data QA and the load spectra (issue 26's budget: QA + spectra on at most
# +10 % over both off; issue 28: with a 20-section route at 10 Hz GPS, +15 %), side by side:
# best of 3 runs, `taskset -c 1`, of the one-hour `analyze --jobs 1` (10 variants), wall and
# user seconds.
#
#   benches/features.sh BIN [DIR]    # BIN: a springride binary; DIR: work files (default
#                                    # /tmp/springride-features)
#
# Makes in DIR, if missing: the one-hour file (`synth --road rural --seconds 3600 --seed 9`, the
# benchmarks' input, GPS and speed at 10 Hz), a 20 km square loop for `synth --track` with the
# same hour driven on it, and a route of 20 sections of 1 km along that loop (GeoJSON, as
# fixtures/route/route.geojson). The cases: all off (`--qa off`, no spectra), QA only (`--qa
# report`, the default), spectra only (`--qa off --spectra`), both, and the route with both.
# A build older than `--qa off` (main before 2026-12-24) cannot turn QA off: there "all off"
# and "QA only" are the same run (QA `report` runs always), said so above the table.
set -euo pipefail
BIN=$(realpath "$1")
DIR=${2:-/tmp/springride-features}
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

qa_off=""
if "$BIN" analyze --help 2>/dev/null | grep -A4 -e "--qa <" | grep -q "possible values:.*off"; then
  qa_off="--qa off"
fi
cases=(
  "all off|hour.mcap|$qa_off"
  "QA only|hour.mcap|"
  "spectra only|hour.mcap|$qa_off --spectra"
  "QA + spectra|hour.mcap|--spectra"
  "route 20 sections + QA + spectra|hour_route.mcap|--route route20.geojson --spectra"
)
declare -A wall user
for _ in 1 2 3; do
  for c in "${cases[@]}"; do
    IFS='|' read -r name file extra <<<"$c"
    # shellcheck disable=SC2086 # $extra: flags, split on purpose
    /usr/bin/time -o time.txt -f "%e %U" taskset -c 1 "$BIN" analyze "$file" $extra \
      --jobs 1 --format json >/dev/null 2>&1
    read -r w u <time.txt
    if [ -z "${wall[$name]:-}" ] || awk "BEGIN{exit !($w < ${wall[$name]})}"; then wall[$name]=$w; fi
    if [ -z "${user[$name]:-}" ] || awk "BEGIN{exit !($u < ${user[$name]})}"; then user[$name]=$u; fi
  done
done
[ -n "$qa_off" ] || echo "(no --qa off in this build: QA report runs in every case)"
base=${user["all off"]}
printf '%-34s %8s %8s %8s\n' case wall_s user_s "user/off"
for c in "${cases[@]}"; do
  IFS='|' read -r name _ _ <<<"$c"
  printf '%-34s %8s %8s %8s\n' "$name" "${wall[$name]}" "${user[$name]}" \
    "$(awk "BEGIN{printf \"%.3f\", ${user[$name]} / $base}")"
done
