#!/usr/bin/env python3
"""Drive the soak of tests/soak/run: HOURS of data through `springride run`, then check it.

usage: soak.py --springride BIN --work DIR --hours H [--python-files N] [--keep] [--input MCAP]
               [--run-bin BIN]   (soak that build's `run`, e.g. a release; checked with BIN)

1. `springride synth --layout live` writes HOURS of the residential road at 1 kHz (the
   daemon's own recording layout, data time from 2026-01-01T00:00:00Z) into DIR/input.mcap
   (`--input`: that file instead, made by the same command; it is not deleted);
2. `springride run` replays it as fast as possible (`speed = 0`: every sample, in order,
   paced only by the daemon) with rotation every 10 min of data, 60 s segments, one variant,
   and a control socket; while it runs, every 0.2 s: VmRSS and VmHWM (/proc/PID/status), the
   open file descriptors (/proc/PID/fd) and the data time (`status` on the socket);
3. checks (every one must hold, else exit 1): exit 0; HOURS × 6 files, each `complete`;
   sorted by name = in data order (start times increasing, 600 s apart); every sample in
   exactly one file (`springride inspect --json`: per file no sequence gap and sample_count =
   last_seq − first_seq + 1; the next file's first_seq = this one's last_seq + 1; 0 … N−1 in
   all); no queue drop; HOURS × 60 result rows; the peak RSS (VmHWM) at the end within 10 %
   of that at data hour 1; the descriptor count the same at hour 1 and at the end (the most
   frequent count in the first and in the last hour of data); the first and last N files read
   by the Python `mcap` reader (tests/python/read_mcap.py) with the same sequence numbers.
Prints the figures (RSS, fds, wall time, rate) as one table; the time series goes to
DIR/monitor.csv.
"""
import argparse
import collections
import json
import os
import socket
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ROTATE_S = 600.0
SEGMENT_S = 60.0
RSS_TOLERANCE = 0.10


def log(msg):
    print(f"soak: {msg}", file=sys.stderr, flush=True)


def fail(msg):
    log(f"FAIL: {msg}")
    sys.exit(1)


def proc_status(pid):
    """VmRSS and VmHWM in kB, or None once the process is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            kv = dict(line.split(":", 1) for line in f if ":" in line)
        return int(kv["VmRSS"].split()[0]), int(kv["VmHWM"].split()[0])
    except (OSError, KeyError, ValueError):
        return None


def fd_count(pid):
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


def data_time_s(sock_path):
    """`status` over the control socket: the data time, s (None when not answering)."""
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(2.0)
            s.connect(sock_path)
            s.sendall(b'{"cmd":"status"}\n')
            buf = b""
            while not buf.endswith(b"\n"):
                chunk = s.recv(65536)
                if not chunk:
                    break
                buf += chunk
        reply = json.loads(buf)
        return float(reply.get("data_time_s") or 0.0), int(reply.get("queue_drops") or 0)
    except (OSError, ValueError):
        return None


def mode(xs):
    return collections.Counter(xs).most_common(1)[0][0] if xs else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--springride", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--hours", type=float, required=True)
    ap.add_argument("--input")
    ap.add_argument("--run-bin", help="the springride whose `run` is soaked (default --springride)")
    ap.add_argument("--python-files", type=int, default=1)
    ap.add_argument("--keep", action="store_true")
    a = ap.parse_args()
    hours, rate = a.hours, 1000.0
    if hours < 2 or hours != int(hours):
        fail("--hours must be a whole number ≥ 2 (hour 1 is compared with the last)")
    work = a.work
    rec = os.path.join(work, "rec")
    os.makedirs(rec, exist_ok=True)
    if os.listdir(rec):
        fail(f"{rec} is not empty")
    seconds = hours * 3600.0
    samples = int(round(seconds * rate))

    # ---- the input: HOURS of the daemon's own layout --------------------------------------
    inp = a.input or os.path.join(work, "input.mcap")
    t0 = time.monotonic()
    if not a.input:
        subprocess.run([a.springride, "synth", "--road", "residential", "--seed", "27",
                        "--seconds", str(seconds), "--sample-rate-hz", str(rate),
                        "--layout", "live", "--gps-rate-hz", "0", "--speed-rate-hz", "0", inp],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    synth_s = time.monotonic() - t0
    log(f"input: {samples} samples, {os.path.getsize(inp) / 1e6:.0f} MB in {synth_s:.1f} s")

    sock = os.path.join(work, "ctl.sock")
    cfg = os.path.join(work, "soak.toml")
    with open(cfg, "w") as f:
        f.write(f"""# tests/soak/soak.py: {hours:g} h of data as fast as the daemon goes
[vehicle]
name = "soak"
[source]
kind = "replay"
[source.replay]
files = [{json.dumps(inp)}]
speed = 0.0
[recorder]
max_file_duration_s = {ROTATE_S}
[analysis]
segment = "fixed"
segment_s = {SEGMENT_S}
stiffness_n_per_mm = [20.0]
[control]
socket = {json.dumps(sock)}
""")

    # ---- the run, watched -----------------------------------------------------------------
    daemon_log = os.path.join(work, "daemon.log")
    series = []  # (wall s, data s, rss kB, hwm kB, fds)
    t0 = time.monotonic()
    with open(daemon_log, "w") as lf:
        p = subprocess.Popen([a.run_bin or a.springride, "run", "--config", cfg, "--output-dir", rec],
                             stdout=subprocess.DEVNULL, stderr=lf)
        drops_seen = 0
        while p.poll() is None:
            # The descriptors first: the status query's own connection is open in the daemon
            # until it has answered (counted right after the query it is there or not by chance).
            fds = fd_count(p.pid)
            st = data_time_s(sock) if os.path.exists(sock) else None
            mem = proc_status(p.pid)
            if st is not None and mem is not None and fds is not None and p.poll() is None:
                series.append((time.monotonic() - t0, st[0], mem[0], mem[1], fds))
                drops_seen = max(drops_seen, st[1])
            time.sleep(0.2)
    wall_s = time.monotonic() - t0
    with open(os.path.join(work, "monitor.csv"), "w") as f:
        f.write("wall_s,data_time_s,vm_rss_kb,vm_hwm_kb,fds\n")
        for row in series:
            f.write(",".join(f"{x:.3f}" if isinstance(x, float) else str(x) for x in row) + "\n")
    with open(daemon_log) as f:
        log_text = f.read()
    if p.returncode != 0:
        fail(f"run exited {p.returncode}:\n{log_text[-3000:]}")
    log(f"run: {wall_s:.1f} s wall, {samples / wall_s / 1e3:.0f} k samples/s, "
        f"{seconds / wall_s:.0f} x real time, {len(series)} status samples")

    problems = []
    # ---- memory and descriptors -----------------------------------------------------------
    first = [r for r in series if r[1] <= 3600.0]
    h1 = [r for r in series if r[1] >= 3600.0]
    last = [r for r in series if r[1] >= seconds - 3600.0]
    if not h1 or not first or not last:
        fail(f"too few status samples to place hour 1 and the last hour ({len(series)})")
    at1, end = h1[0], series[-1]
    hwm1, hwm_end = at1[3], end[3]
    fds1, fds_end = mode([r[4] for r in first]), mode([r[4] for r in last])
    growth = (hwm_end - hwm1) / hwm1
    if growth > RSS_TOLERANCE:
        problems.append(f"peak RSS grew {100 * growth:.1f} % from hour 1 ({hwm1} kB) to "
                        f"hour {hours:g} ({hwm_end} kB)")
    if fds1 != fds_end:
        problems.append(f"open descriptors: {fds1} in hour 1, {fds_end} in the last hour")
    if drops_seen:
        problems.append(f"status showed {drops_seen} queue drops")

    # ---- the files ------------------------------------------------------------------------
    files = sorted(os.path.join(rec, n) for n in os.listdir(rec) if n.endswith(".mcap"))
    want_files = int(round(seconds / ROTATE_S))
    if len(files) != want_files:
        problems.append(f"{len(files)} files, expected {want_files}")
    out = subprocess.run([a.springride, "inspect", "--json", *files], check=True,
                         capture_output=True, text=True).stdout
    reports = json.loads(out)
    next_seq, prev_start = 0, None
    for r in reports:
        name = os.path.basename(r["path"])
        if r["status"] != "complete":
            problems.append(f"{name}: {r['status']}")
        if r["first_seq"] is None:
            problems.append(f"{name}: no samples")
            continue
        if r["first_seq"] != next_seq:
            problems.append(f"{name}: first sequence {r['first_seq']}, expected {next_seq}")
        if r["seq_gaps"] or r["sample_count"] != r["last_seq"] - r["first_seq"] + 1:
            problems.append(f"{name}: {r['sample_count']} samples over sequence "
                            f"{r['first_seq']}..{r['last_seq']}, {r['seq_gaps']} gaps")
        start = r["start_log_time_ns"]
        if prev_start is not None and abs((start - prev_start) * 1e-9 - ROTATE_S) > 1.0:
            problems.append(f"{name}: starts {(start - prev_start) * 1e-9:.3f} s after the "
                            f"previous file (sorted by name), expected {ROTATE_S:g}")
        if r["diagnostics"].get("queue_drop"):
            problems.append(f"{name}: queue_drop diagnostics")
        prev_start = start
        next_seq = r["last_seq"] + 1
    if next_seq != samples:
        problems.append(f"sequence numbers 0..{next_seq - 1} recorded, expected 0..{samples - 1}")
    results = [n for n in os.listdir(rec) if n.endswith("_results.jsonl")]
    rows = sum(1 for _ in open(os.path.join(rec, results[0]))) if len(results) == 1 else 0
    want_rows = int(round(seconds / SEGMENT_S))
    if rows != want_rows:
        problems.append(f"{rows} result rows, expected {want_rows} ({results})")

    # ---- the Python reader on the first and last files ------------------------------------
    py_checked = []
    k = a.python_files
    pick = files[:k] + [f for f in files[-k:] if f not in files[:k]] if k > 0 else []
    by_path = {r["path"]: r for r in reports}
    if pick:
        out = subprocess.run([sys.executable, os.path.join(ROOT, "tests/python/read_mcap.py"),
                              *pick], check=True, capture_output=True, text=True).stdout
        for line in out.splitlines():
            got = json.loads(line)
            want = by_path.get(got["file"]) or by_path.get(os.path.abspath(got["file"]))
            for how in ("default", "nonseeking"):
                g = got[how]
                if not (g["ok"] and g["consecutive"] and want
                        and (g["first_seq"], g["last_seq"]) == (want["first_seq"], want["last_seq"])):
                    problems.append(f"{os.path.basename(got['file'])}: Python reader ({how}) {g}")
            py_checked.append(os.path.basename(got["file"]))

    # ---- the figures ----------------------------------------------------------------------
    print(f"| soak {hours:g} h at {rate:g} Hz | hour 1 | hour {hours:g} (end) |")
    print("|---|---|---|")
    print(f"| VmHWM (peak RSS), kB | {hwm1} | {hwm_end} ({100 * growth:+.1f} %) |")
    print(f"| VmRSS, kB | {at1[2]} | {end[2]} |")
    print(f"| open fds (most frequent) | {fds1} | {fds_end} |")
    print(f"| open fds over the run | min {min(r[4] for r in series)} | max {max(r[4] for r in series)} |")
    print(f"| files / result rows | {len(files)} | {rows} |")
    print(f"| wall time (synth / run) | {synth_s:.1f} s | {wall_s:.1f} s "
          f"({samples / wall_s / 1e3:.0f} k samples/s, {seconds / wall_s:.0f} x real time) |")
    print(f"| Python reader | {', '.join(py_checked) or '-'} | |")
    if problems:
        for m in problems:
            log(f"FAIL: {m}")
        log(f"work directory kept: {work}")
        sys.exit(1)
    if not a.keep:
        for f in files + ([] if a.input else [inp]):
            os.unlink(f)
    log("PASS")


if __name__ == "__main__":
    main()
