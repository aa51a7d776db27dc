#!/usr/bin/env python3
"""Drive the power cuts of tests/power-cut/run and check what each leaves on the disk image.

usage: cut.py --work DIR --seed N --cuts N --initrd CPIO --springride BIN --config TOML -- QEMU...

Per cut: boot qemu (the rest of the command line: tests/vcan-vm/vm-common.sh's VM_QEMU_ARGS)
with the image as a virtio disk, wait for the planned moment on the console, SIGKILL qemu,
then check the image on the host (tests/power-cut/run's header says what and why). Exit 0 only
if every cut passed. Prints one table row per cut and the worst loss.
"""
import argparse
import concurrent.futures
import hashlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
IMG_MIB = 128
# Cut kinds: a random moment after the daemon starts; just before a rotation (predicted from
# the data time); just after one (the old file finalised, the next being created and named);
# after /init sent SIGTERM (during or after the finalisation at shutdown).
KINDS = ("random", "rot-pre", "rot-post", "shutdown")
STATUS_RE = re.compile(r"^CUT_STATUS t=([0-9.e+-]+) samples=(\d+)")
STOPPED_RE = re.compile(r"springride stopped samples=(\d+)")
ANSI_RE = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def log(msg):
    print(f"power-cut: {msg}", file=sys.stderr, flush=True)


class Console:
    """qemu's serial console, read by a thread: (host monotonic time, line) pairs."""

    def __init__(self, proc, path):
        self.proc, self.lines, self.cv = proc, [], threading.Condition()
        self.t0 = time.monotonic()
        self.out = open(path, "w")
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for raw in self.proc.stdout:
            line = ANSI_RE.sub("", raw.decode("utf-8", "replace").rstrip("\r\n").replace("\r", ""))
            with self.cv:
                self.lines.append((time.monotonic(), line))
                self.cv.notify_all()
            self.out.write(f"{time.monotonic() - self.t0:7.2f} {line}\n")
        with self.cv:
            self.cv.notify_all()

    def wait_for(self, pred, deadline, start=0):
        """Index of the first line from `start` with pred(line), or None at the deadline/EOF."""
        with self.cv:
            i = start
            while True:
                while i < len(self.lines):
                    if pred(self.lines[i][1]):
                        return i
                    i += 1
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self.thread.is_alive()):
                    return None
                self.cv.wait(min(left, 0.05))

    def close(self):
        self.thread.join(timeout=5)
        self.out.close()


def boot(qemu, initrd, tools, img, append, log_path):
    cmd = qemu + ["-nic", "none", "-initrd", initrd,
                  "-drive", f"file={img},if=virtio,format=raw,cache=none,aio=threads",
                  "-drive", f"file={tools},if=virtio,format=raw,readonly=on",
                  "-append", f"console=ttyS0 panic=-1 quiet loglevel=3 mitigations=off no_timer_check {append}"]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    return proc, Console(proc, log_path)


def kill(proc):
    try:
        os.kill(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def read_image(img, snap, run_dir, out_dir):
    """The image as the kernel would find it at the next mount, read without mounting: a copy,
    its journal replayed by e2fsck (as the kernel does), a full read-only check, rdump."""
    shutil.copyfile(img, snap)
    fs = {}
    hdr = run(["dumpe2fs", "-h", snap]).stdout
    fs["needs_recovery"] = "needs_recovery" in hdr
    pre = run(["e2fsck", "-n", snap])
    fs["e2fsck_n"] = pre.returncode
    rep = run(["e2fsck", "-p", "-E", "journal_only", snap])
    fs["replay_rc"] = rep.returncode
    post = run(["e2fsck", "-fn", snap])
    fs["clean"] = post.returncode == 0
    fs["e2fsck_post"] = (post.stdout + post.stderr).strip()
    if os.path.exists(out_dir):
        shutil.rmtree(out_dir)
    os.makedirs(out_dir)
    d = run(["debugfs", "-R", f"rdump /{run_dir} {out_dir}", snap])
    fs["rdump"] = (d.stdout + d.stderr).strip()
    os.remove(snap)
    return fs, os.path.join(out_dir, run_dir)


def json_lines(out):
    return [json.loads(l) for l in out.splitlines() if l.startswith("{")]


def readers(paths):
    """Per file: node stream, node indexed, python default, python nonseeking results."""
    res = {p: {} for p in paths}
    if not paths:
        return res
    node = os.path.join(ROOT, "tests/node/check_mcap.mjs")
    for mode in ("stream", "indexed"):
        r = run(["node", node, mode] + paths)
        for j in json_lines(r.stdout):
            res[j["file"]]["node_" + mode] = {
                "ok": j["ok"], "error": j["error"], "accel": j["accel"],
                "first": j["accel_seq_first"], "last": j["accel_seq_last"],
                "consecutive": j["accel_seq_consecutive"]}
    r = run(["python3", os.path.join(ROOT, "tests/python/read_mcap.py")] + paths)
    for j in json_lines(r.stdout):
        for k in ("default", "nonseeking"):
            v = j.get(k, {"ok": False, "error": "no result", "accel": 0})
            res[j["file"]]["py_" + k] = {
                "ok": v["ok"], "error": v.get("error"), "accel": v.get("accel", 0),
                "first": v.get("first_seq"), "last": v.get("last_seq"),
                "consecutive": v.get("consecutive", True)}
    for p in paths:
        for k in ("node_stream", "node_indexed", "py_default", "py_nonseeking"):
            res[p].setdefault(k, {"ok": False, "error": "reader printed nothing", "accel": 0})
    return res


def check_files(files_dir, springride, problems):
    """Every .mcap file readable as is (both stream readers) or after `springride recover`
    (then by all four readers); returns [(name, first, last, count, how)] in name order."""
    names = sorted(n for n in os.listdir(files_dir) if n.endswith(".mcap")) if os.path.isdir(files_dir) else []
    paths = [os.path.join(files_dir, n) for n in names]
    res = readers(paths)
    out, to_recover = [], []
    for p in paths:
        r = res[p]
        as_is = r["node_stream"]["ok"] and r["py_nonseeking"]["ok"]
        if not as_is:
            to_recover.append(p)
        else:
            out.append((p, r, "as is" if r["node_indexed"]["ok"] and r["py_default"]["ok"] else "stream"))
    rec_dir = os.path.join(os.path.dirname(files_dir), "recovered")
    os.makedirs(rec_dir, exist_ok=True)
    rec_paths = {}
    for p in to_recover:
        q = os.path.join(rec_dir, os.path.basename(p))
        rr = run([springride, "recover", "--force", "--log", "warn", p, q])
        if rr.returncode != 0 and not os.path.exists(q):
            problems.append(f"{os.path.basename(p)} ({os.path.getsize(p)} B): not readable and "
                            f"`springride recover` failed: {rr.stderr.strip()[-300:]}")
            continue
        rec_paths[p] = q
    rres = readers(list(rec_paths.values()))
    for p, q in rec_paths.items():
        r = rres[q]
        bad = [k for k, v in r.items() if not v["ok"]]
        if bad:
            problems.append(f"{os.path.basename(p)}: recovered file not readable by {bad}: "
                            f"{[r[k]['error'] for k in bad]}")
            continue
        out.append((p, r, "recovered"))
    out.sort(key=lambda x: os.path.basename(x[0]))
    files = []
    for p, r, how in out:
        counts = {k: v["accel"] for k, v in r.items() if v["ok"]}
        if len(set(counts.values())) > 1:
            problems.append(f"{os.path.basename(p)}: readers disagree on the sample count {counts}")
        v = r["py_nonseeking"]
        if not v["consecutive"]:
            problems.append(f"{os.path.basename(p)}: sequence numbers not consecutive inside the file")
        files.append((os.path.basename(p), v["first"], v["last"], v["accel"], how))
    return files


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def plan_cuts(rng, n):
    kinds = [KINDS[i % len(KINDS)] for i in range(n)]
    rng.shuffle(kinds)
    plans = []
    for k in kinds:
        if k == "random":
            plans.append({"kind": k, "after_s": rng.uniform(0.0, 6.0)})
        elif k == "rot-pre":
            # (the status line is ~0.1-0.2 s old when it arrives: aim earlier)
            plans.append({"kind": k, "rotation": rng.choice((1, 2)), "offset_s": rng.uniform(-0.3, 0.0)})
        elif k == "rot-post":
            plans.append({"kind": k, "rotation": rng.choice((1, 2)), "offset_s": rng.uniform(0.0, 0.2)})
        else:
            plans.append({"kind": k, "term_ms": rng.randint(1500, 4000), "offset_s": rng.uniform(0.0, 1.5)})
    return plans


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--cuts", type=int, required=True)
    ap.add_argument("--initrd", required=True)
    ap.add_argument("--tools", required=True)
    ap.add_argument("--springride", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("qemu", nargs="+")
    a = ap.parse_args()

    with open(a.config, "rb") as f:
        cfg = tomllib.load(f)
    rate = cfg["source"]["synthetic"]["sample_rate_hz"]
    sync_s = cfg["recorder"]["sync_interval_s"]
    flush_s = cfg["recorder"]["flush_interval_s"]
    rot_s = cfg["recorder"]["max_file_duration_s"]
    limit = round((sync_s + flush_s) * rate)

    img = os.path.join(a.work, "disk.img")
    if os.path.exists(img):
        os.remove(img)
    r = run(["mkfs.ext4", "-q", "-F", "-L", "powercut", "-E", "lazy_itable_init=0,lazy_journal_init=0",
             img, f"{IMG_MIB}M"])
    if r.returncode != 0:
        log(f"FAIL: mkfs.ext4: {r.stderr}")
        return 1
    rng = random.Random(a.seed)
    plans = plan_cuts(rng, a.cuts)
    rows, failures, hashes = [], 0, {}
    t_all = time.monotonic()

    def compare_prev(con, n_prev):
        """The previous run's files hashed in the guest after the kernel's journal replay
        against the host's extraction (e2fsck's replay)."""
        seen = {}
        for _, line in con.lines:
            if line.startswith("CUT_PREV "):
                _, n, h, name = line.split(" ", 3)
                if int(n) == n_prev:
                    seen[name] = h
        want = hashes.get(n_prev, {})
        if seen != want:
            diff = sorted(set(seen.items()) ^ set(want.items()))
            return [f"run {n_prev}: the kernel's replay differs from e2fsck's: {diff[:6]}"]
        return []


    def check_cut(i, plan, files_dir, problems, fs, since_start, finalised, term_sent, stopped,
                  st_samples, st_est, t_up, t_kill, tail):
        files = check_files(files_dir, a.springride, problems) if os.path.isdir(files_dir) else []
        # Continuity over the run's files: 0, 1, 2, ... in name order, no gap, no duplicate.
        expect = 0
        for name, first, last, count, _how in files:
            if count == 0:
                continue
            if first != expect:
                problems.append(f"{name}: starts at seq {first}, expected {expect} "
                                f"({'gap' if first > expect else 'duplicate'})")
            expect = last + 1
        recorded = expect
        if stopped:
            # A completed shutdown: nothing may be lost.
            lost = lost_est = stopped[-1] - recorded
            if lost != 0:
                problems.append(f"the daemon stopped cleanly with {stopped[-1]} samples, {recorded} on disk")
        else:
            lost = max(0, st_samples - recorded)
            lost_est = max(0, st_est - recorded)
            if lost > limit:
                problems.append(f"lost {lost} samples > {limit} (sync_interval_s + flush_interval_s)")
        # The daemon's result files beside the recording (written by the app, not the recorder;
        # derived data, `analyze` recomputes them from the .mcap): reported, not judged.
        others = sorted(n for n in os.listdir(files_dir) if not n.endswith(".mcap")) \
            if os.path.isdir(files_dir) else []
        summary = [n for n in others if n.endswith(".summary.json")]
        side = ("summary" if summary else "no summary") if stopped else "-"
        warn = []
        if stopped and not summary:
            warn.append(f"  cut {i}: warning: the daemon stopped cleanly before the cut, but no "
                        f"*_results.summary.json survived (files: {others})")
        ok = not problems
        how = ",".join(sorted({h for *_, h in files})) or "-"
        row = (i, plan["kind"], since_start, finalised, term_sent, bool(stopped), len(files), how,
               fs["needs_recovery"], st_samples, recorded, lost, lost_est, side, ok)
        msgs = [f"cut {i:2d}/{len(plans)} {plan['kind']:8s} at {since_start:5.2f} s: {len(files)} files "
                f"({how}), status {st_samples}, on disk {recorded}, lost {lost} "
                f"({lost / rate:.3f} s){'' if ok else ' FAIL'} [boot {t_up:.1f} s, check "
                f"{time.monotonic() - t_kill:.1f} s]"]
        msgs += [f"  cut {i}: {p}" for p in problems] + warn
        if not ok:
            msgs.append("  console tail:\n" + "\n".join(tail))
        return row, msgs

    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    jobs = []
    for i, plan in enumerate(plans, 1):
        cut_dir = os.path.join(a.work, f"cut-{i:02d}")
        shutil.rmtree(cut_dir, ignore_errors=True)
        os.makedirs(cut_dir)
        problems = []
        append = f"cut_run={i} cut_term={plan.get('term_ms', 0)}"
        kill_at = None
        for attempt in range(1, 4):
            # A boot that dies before /init mounts the disk (TCG on a loaded host: a kernel
            # panic in the timer check) is no result about power cuts: boot again.
            t_boot = time.monotonic()
            proc, con = boot(a.qemu, a.initrd, a.tools, img, append,
                             os.path.join(cut_dir, f"console{'' if attempt == 1 else attempt}.log"))
            deadline = t_boot + 90
            start = con.wait_for(lambda l: "CUT_MOUNTED" in l or l.startswith(("CUT_START", "CUT_ERROR")),
                                 deadline)
            if start is not None and "CUT_MOUNTED" in con.lines[start][1]:
                start = con.wait_for(lambda l: l.startswith(("CUT_START", "CUT_ERROR")), deadline, start)
                break
            kill(proc)
            con.close()
            last = next((l for _, l in reversed(con.lines) if l.strip()), "")
            log(f"cut {i}: boot {attempt} failed before mounting the disk ({last[-120:]}); booting again")
        else:
            start = None
        if start is None or con.lines[start][1].startswith("CUT_ERROR"):
            problems.append("the VM did not start the daemon" + (f": {con.lines[start][1]}" if start is not None else ""))
        else:
            problems += compare_prev(con, i - 1) if i > 1 else []
            t_start = con.lines[start][0]
            k = plan["kind"]
            if k == "random":
                kill_at = t_start + plan["after_s"]
            elif k == "rot-pre":
                # The file rotates when its data spans rot_s: predict the wall time of the n-th
                # boundary from a status line (the synthetic source runs at real time).
                j = con.wait_for(lambda l: (m := STATUS_RE.match(l)) is not None and float(m[1]) > 0.3,
                                 deadline, start)
                if j is not None:
                    t_data = float(STATUS_RE.match(con.lines[j][1])[1])
                    kill_at = con.lines[j][0] + plan["rotation"] * rot_s - t_data + plan["offset_s"]
            elif k == "rot-post":
                n = plan["rotation"]
                j = start
                for _ in range(n):
                    j = con.wait_for(lambda l: "recording file finalised" in l, deadline, j + 1) if j is not None else None
                if j is not None:
                    kill_at = con.lines[j][0] + plan["offset_s"]
            else:
                j = con.wait_for(lambda l: l.startswith("CUT_TERM"), deadline, start)
                if j is not None:
                    kill_at = con.lines[j][0] + plan["offset_s"]
            if kill_at is None:
                problems.append(f"{k}: the moment to cut never came (see {cut_dir}/console.log)")
        if kill_at is not None:
            time.sleep(max(0.0, kill_at - time.monotonic()))
        t_kill = time.monotonic()
        kill(proc)
        t_up = (t_start - t_boot) if start is not None else float("nan")
        con.close()
        # What the daemon had done before the cut (lines received before the kill).
        before = [l for t, l in con.lines if t <= t_kill]
        statuses = [STATUS_RE.match(l) for l in before]
        statuses = [m for m in statuses if m]
        st_samples = int(statuses[-1][2]) if statuses else 0
        # The samples generated up to the kill, extrapolated from the last status line's
        # arrival (real-time source; includes the console's latency, so an upper estimate).
        st_times = [t for t, l in con.lines if t <= t_kill and STATUS_RE.match(l)]
        st_est = st_samples + round((t_kill - st_times[-1]) * rate) if st_times else 0
        stopped = [int(m[1]) for l in before if (m := STOPPED_RE.search(l))]
        finalised = sum("recording file finalised" in l for l in before)
        term_sent = any(l.startswith("CUT_TERM") for l in before)
        since_start = t_kill - t_start if start is not None else float("nan")

        fs, files_dir = read_image(img, os.path.join(cut_dir, "snap.img"), f"run-{i}",
                                   os.path.join(cut_dir, "files"))
        if not fs["clean"]:
            problems.append(f"filesystem not clean after the journal replay: {fs['e2fsck_post'][-400:]}")
        hashes[i] = {n: sha256(os.path.join(files_dir, n)) for n in sorted(os.listdir(files_dir))} \
            if os.path.isdir(files_dir) else {}
        log(f"cut {i:2d}/{len(plans)} {plan['kind']:8s} killed at {since_start:5.2f} s (boot {t_up:.1f} s), "
            f"last status {st_samples} samples, {finalised} file(s) finalised, "
            f"journal {'to replay' if fs['needs_recovery'] else 'clean'}")
        # The readers and `recover` (the slow part) run while the next cut's VM boots.
        jobs.append(pool.submit(check_cut, i, plan, files_dir, problems, fs, since_start, finalised,
                                term_sent, stopped, st_samples, st_est, t_up, t_kill,
                                [l for _, l in con.lines[-15:]]))

    for job in jobs:
        row, msgs = job.result()
        rows.append(row)
        failures += not row[-1]
        for m in msgs:
            log(m)

    # A last boot: the kernel's replay of the last cut against the host's.
    proc, con = boot(a.qemu, a.initrd, a.tools, img, "cut_run=0 cut_term=0", os.path.join(a.work, "verify.log"))
    j = con.wait_for(lambda l: l.startswith("CUT_PREV_DONE") or l.startswith("CUT_ERROR"), time.monotonic() + 90)
    if j is None or con.lines[j][1].startswith("CUT_ERROR"):
        log("FAIL: the verification boot did not mount the image")
        failures += 1
    else:
        for p in compare_prev(con, len(plans)):
            log(f"FAIL: {p}")
            failures += 1
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        kill(proc)
    con.close()

    print(f"\npower cuts (seed {a.seed}; sync_interval_s {sync_s}, flush_interval_s {flush_s}, "
          f"{rate:.0f} Hz; limit {limit} samples):")
    print(f"{'cut':>3} {'kind':8} {'at_s':>5} {'rot':>3} {'term':>4} {'stop':>4} {'files':>5} "
          f"{'read':9} {'jrnl':>4} {'status':>6} {'on_disk':>7} {'lost':>5} {'lost_s':>6} {'est_s':>6} "
          f"{'results':10}  result")
    for (i, kind, at, rot, term, stop, nf, how, jr, st, rec, lost, est, side, ok) in rows:
        print(f"{i:>3} {kind:8} {at:5.2f} {rot:>3} {'y' if term else '-':>4} {'y' if stop else '-':>4} "
              f"{nf:>5} {how:9} {'y' if jr else '-':>4} {st:>6} {rec:>7} {lost:>5} {lost / rate:6.3f} "
              f"{est / rate:6.3f} {side:10}  {'ok' if ok else 'FAIL'}")
    print("columns: at_s = cut, s after /init started the daemon; rot = files finalised before the "
          "cut; term = SIGTERM sent; stop = the daemon had stopped cleanly (then nothing may be lost); "
          "read = as is (all four readers) / stream (the two stream readers; the indexed ones need "
          "`recover`) / recovered; jrnl = journal to replay; status = samples at the last status "
          "line; on_disk = samples in the files (seq 0..on_disk-1); lost = status - on_disk "
          "(after a clean stop: the daemon's count - on_disk); est_s = the loss with the status "
          "extrapolated to the kill at the source's real-time rate (an upper estimate)")
    cut_rows = [r for r in rows if not r[5]]
    worst = max(cut_rows, key=lambda r: r[11], default=None)
    worst_est = max(cut_rows, key=lambda r: r[12], default=None)
    if worst:
        print(f"worst loss: {worst[11]} samples = {worst[11] / rate:.3f} s (cut {worst[0]}, {worst[1]}); "
              f"extrapolated to the kill: {worst_est[12] / rate:.3f} s (cut {worst_est[0]}); over "
              f"{len(rows)} cuts, sync_interval_s {sync_s}, flush_interval_s {flush_s}")
    print(f"{len(rows) - failures} of {len(rows)} cuts ok in {time.monotonic() - t_all:.0f} s")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
