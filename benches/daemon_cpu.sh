#!/usr/bin/env bash
# The daemon's CPU budget (issue 28; not part of CI; run by hand):
#
#   bash benches/daemon_cpu.sh [-s SECS] [-r RUNS] [-m MODES] [-t STRACE_SECS] BIN [BIN ...]
#
# The target configuration: the synthetic road at 1 kHz real time, recording, 10 variants, `[gps]`
# from a real gpsd fed 10 Hz NMEA by gpsfake (fixtures/gps/route.nmea, 3 sentences per epoch,
# looped), three `[[trigger]]`s (abs_accel_mps2, running_aw_mps2, damage_rate_per_s; alarms
# on), the control socket, and `--live` with one client reading every channel at full rate
# (tests/foxglove/bench_client.mjs; mode `client`) or without a client (mode `noclient`).
# Every BIN runs AT THE SAME TIME as the others, on the same gpsd, so they share the load; the
# figure is CPU seconds per wall second from /proc/PID/stat (utime + stime) over SECS (default
# 120) after a 5 s start, and the wake-ups per second (voluntary context switches of all its
# threads, which the load does not change). RUNS (default 1) repeats each mode. With -t, each BIN is then traced
# one after the other by `strace -c -f` for STRACE_SECS: syscalls per second (load-independent).
#
# Needs gpsd + gpsd-clients (gpsfake), node with tests/foxglove/node_modules (`npm ci` there).
set -euo pipefail
secs=120 runs=1 modes="noclient client" strace_s=0
while getopts "s:r:m:t:" o; do
  case $o in
    s) secs=$OPTARG ;; r) runs=$OPTARG ;; m) modes=$OPTARG ;; t) strace_s=$OPTARG ;;
    *) exit 2 ;;
  esac
done
shift $((OPTIND - 1))
[ $# -ge 1 ] || { echo "usage: $0 [-s SECS] [-r RUNS] [-m MODES] [-t STRACE_SECS] BIN..." >&2; exit 2; }
root=$(cd "$(dirname "$0")/.." && pwd)
tmp=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
tck=$(getconf CLK_TCK)
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
cpu_of() { awk '{print $14 + $15}' "/proc/$1/stat"; }
# Voluntary context switches (wake-ups) of every thread of PID so far.
wakes_of() { cat /proc/"$1"/task/*/status 2>/dev/null | awk '/^voluntary_ctxt_switches/{n += $2} END{print n + 0}'; }

gps_port=$(free_port)
# 3 sentences (RMC, GGA, VTG) per epoch every 1/30 s: 10 fixes per second.
gpsfake -q -c 0.0333 -P "$gps_port" "$root/fixtures/gps/route.nmea" >/dev/null 2>"$tmp/gpsfake.log" &
pids+=($!)
sleep 2

config() { # dir -> config file
  cat > "$1/daemon.toml" <<TOML
[vehicle]
name = "bench"
[source]
kind = "synthetic"
[source.synthetic]
road = "residential"
seed = 1
sample_rate_hz = 1000.0
speed = 1.0
[recorder]
output_dir = "$1/rec"
[gps]
kind = "gpsd"
address = "127.0.0.1:$gps_port"
[control]
socket = "$1/control.sock"
[[trigger]]
name = "pothole"
signal = "abs_accel_mps2"
above = 30.0
pre_s = 2.0
post_s = 3.0
holdoff_s = 10.0
alarm = true
[[trigger]]
name = "rough"
signal = "running_aw_mps2"
above = 3.0
pre_s = 2.0
post_s = 3.0
holdoff_s = 10.0
alarm = true
[[trigger]]
name = "damage"
signal = "damage_rate_per_s"
variant = 20.0
above = 1e-6
pre_s = 2.0
post_s = 3.0
holdoff_s = 10.0
alarm = true
TOML
  echo "$1/daemon.toml"
}

one_run() { # mode, run index
  local mode=$1 i=$2 n=0 dpids=() cpids=() ports=()
  for bin in "${bins[@]}"; do
    local d="$tmp/$mode-$i-$n" port
    mkdir -p "$d"
    port=$(free_port)
    "$bin" run --config "$(config "$d")" --live "127.0.0.1:$port" 2>"$d/log" &
    dpids+=($!); pids+=($!); ports+=("$port")
    n=$((n + 1))
  done
  if [ "$mode" = client ]; then
    for port in "${ports[@]}"; do
      (cd "$root/tests/foxglove" && exec node bench_client.mjs "$port" read) >"$tmp/client-$port.log" 2>&1 &
      cpids+=($!); pids+=($!)
    done
  fi
  sleep 5
  local t0 t1 c0=() c1=() w0=() w1=()
  t0=$(date +%s.%N)
  for p in "${dpids[@]}"; do c0+=("$(cpu_of "$p")"); w0+=("$(wakes_of "$p")"); done
  sleep "$secs"
  t1=$(date +%s.%N)
  for p in "${dpids[@]}"; do c1+=("$(cpu_of "$p")"); w1+=("$(wakes_of "$p")"); done
  local load; load=$(cut -d' ' -f1-3 /proc/loadavg)
  if [ "$strace_s" != 0 ]; then
    for k in "${!dpids[@]}"; do
      local out="$tmp/strace-$mode-$i-$k"
      timeout -s INT "$strace_s" strace -c -f -q -p "${dpids[$k]}" -o "$out" >/dev/null 2>&1 || true
      local total; total=$(awk '$NF=="total"{print $4}' "$out" 2>/dev/null || echo 0)
      echo "  strace ${bins[$k]} ($mode): $(python3 -c "print(f'{$total/$strace_s:.0f}')") syscalls/s over $strace_s s; top:"
      awk 'NR>2 && $1 ~ /^[0-9.]+$/ && $NF!="total"{print $4, $NF}' "$out" | sort -rn | head -6 |
        while read -r c s; do echo "    $s $(python3 -c "print(f'{$c/$strace_s:.0f}')")/s"; done
    done
  fi
  for k in "${!dpids[@]}"; do
    kill -INT "${dpids[$k]}" 2>/dev/null || true
  done
  for p in "${dpids[@]}" "${cpids[@]}"; do wait "$p" 2>/dev/null || true; done
  for k in "${!dpids[@]}"; do
    python3 -c "print(f'$mode run $i: {(${c1[$k]}-${c0[$k]})/$tck/($t1-$t0)*100:.3f} % of one core, {(${w1[$k]}-${w0[$k]})/($t1-$t0):.1f} wake-ups/s over {$t1-$t0:.0f} s  ${bins[$k]}  (load $load)')"
  done
}

bins=("$@")
for i in $(seq 1 "$runs"); do
  for mode in $modes; do one_run "$mode" "$i"; done
done
