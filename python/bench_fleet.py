"""Fleet pipeline throughput on this machine: N one-hour recordings in a loopback S3 store (its
own process), the pipeline on one core and on Ray local with 2 CPUs, and where the time goes.

    python -P python/bench_fleet.py HOUR.mcap [HOUR2.mcap ...] [--copies 64]
        [--runs serial:1,ray:1,ray:2] [--no-pin] [--server moto|s3s-fs|s3rver]
        [--cli target/x86_64-unknown-linux-gnu/release/springride]

A run is ENGINE:CPUS. ``serial:1`` is the same task function one after the other in this
process (``fleet.run_serial``); ``threads:N`` is N threads of this process
(``fleet.run_threads``, what ``--engine auto`` runs on one machine; ``threads:N:0.5`` two per
CPU); ``ray:N`` is Ray local with N CPUs (``fleet.run_ray``; ``ray:N:0.5`` reserves half a CPU
per task, so two run per CPU), its
workers started and warmed up (springride imported) before the clock starts, the start-up
reported apart. With pinning (the default) a run with N CPUs restricts everything it measures
to the first N cores (``sched_setaffinity``): this process, Ray's processes (they inherit it)
and the S3 server, so "one core" is the whole system on one core, the server that serves the
reads included, and a 2-CPU run is the same system given a second core. ``--no-pin`` leaves
every process free to use both cores (the serial run then gets the server's work done on the
other core for free). Prints JSON lines:
``reference`` (the CLI's own ``analyze`` of each input file: wall and user CPU,
the minimum of three runs), ``stages`` (one object, minimum of three: the GET alone, with the
client's and the server's CPU; ``springride.analyze`` on the path, on ``bytes``, on the GET's
stream; the Parquet write), then one line per run (files/s, × real time, × real time per
core, speed-up over 1 CPU, the server's CPU seconds during the run, the mean task CPU, the
load average) and a ``summary``. Not a test: timings depend on the machine's load.

Servers: ``moto`` (Python, objects in memory; what the CI tests use), ``s3s-fs`` (Rust, objects
as files; ``cargo install s3s-fs@0.14.1 --locked --features binary``, its binary given with
``--s3s-fs-bin`` or found on PATH), ``s3rver`` (Node, objects as files; ``npm install
s3rver@3.7.1``, ``--s3rver-bin``).

**Local mode** (``--local``; issue 28's "fleet on every core"): no object store, a folder of
one-hour files, and the fleet command run as a user runs it, start-up included:

    python -P python/bench_fleet.py --local [--files 24,64] [--dir /var/tmp/springride-fleet]
        [--local-runs serial:1,threads:2,ray:1,ray:2,auto] [--repeat 3]
        [--cli target/x86_64-unknown-linux-gnu/release/springride]

makes ``max(--files)`` one-hour recordings with ``springride synth --seconds 3600 --seed I``
(distinct seeds, alternately residential and rural, in eight vehicle folders) under ``--dir``
if they are not there: ``--distinct`` of them (default all) made, the others hard links to
them, and links also when the free space runs short (2 GB kept; it says so), then a folder
per count of hard links to the first N; reads them all once (the page cache then holds them,
as the runs assume: ~207 MB a file, so 64 distinct need ~13 GB of disk and of RAM);
then, ``--repeat`` times in turn, runs ``python -m springride.fleet FOLDER OUT --engine E
--num-cpus N --json --segment 60`` into a fresh OUT for every count and run (``ENGINE:CPUS``,
``auto`` = no ``--engine``, all cores), with a run of N CPUs pinned to the first N cores
(``sched_setaffinity`` before exec; Ray's processes inherit it). Per run it prints the wall
time as a user sees it (process start to exit: imports, Ray's start-up and shutdown included),
the engine's own wall time and start-up from the run's summary, × real time and × real time
per core (over the user's wall), the busy CPU seconds of the pinned cores per file
(``/proc/stat``), and at the end a ``local_summary``: best and mean of each run and count,
``ray:2`` over ``ray:1``, and every run over ``serial:1``.
"""

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import boto3
import psutil
import pyarrow.parquet as pq

import springride
from springride import fleet

FLAGS = ["--segment", "60"]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("hours", nargs="*",
                   help="one-hour recordings (S3 mode: uploaded; --local: not needed)")
    p.add_argument("--local", action="store_true",
                   help="local-folder mode: synth the files, run the fleet CLI as a user does")
    p.add_argument("--files", default="24,64", help="--local: file counts, comma-separated")
    p.add_argument("--dir", default="/var/tmp/springride-fleet",
                   help="--local: where the recordings are made (and kept)")
    p.add_argument("--local-runs", default="serial:1,threads:2,ray:1,ray:2,auto",
                   help="--local: ENGINE:CPUS runs (serial, threads, ray, dask; auto = the "
                        "default engine on every core)")
    p.add_argument("--repeat", type=int, default=3, help="--local: rounds of every run")
    p.add_argument("--distinct", type=int,
                   help="--local: distinct files to synth (default: all); the others are hard "
                        "links to them (also when the disk is short)")
    p.add_argument("--springride", help="--local: the CLI that synths the files (default: "
                   "--cli, else springride on PATH)")
    p.add_argument("--copies", type=int, default=64)
    p.add_argument("--runs", default="serial:1,ray:1,ray:2",
                   help="runs in order, ENGINE:CPUS[:CPUS_PER_TASK] (engine serial, threads or ray)")
    p.add_argument("--no-pin", action="store_true",
                   help="do not restrict a run (and the server) to its first CPUS cores")
    p.add_argument("--server", choices=["moto", "s3s-fs", "s3rver"], default="moto")
    p.add_argument("--s3s-fs-bin", default=shutil.which("s3s-fs") or "s3s-fs")
    p.add_argument("--s3rver-bin", default=shutil.which("s3rver") or "s3rver")
    p.add_argument("--cli", help="the springride CLI, for the `analyze` reference")
    p.add_argument("--no-stages", action="store_true", help="skip the per-stage measurement")
    a = p.parse_args()
    if a.local:
        return local_main(a)
    if not a.hours:
        p.error("give one-hour recordings (or --local)")
    key, secret = ("S3RVER", "S3RVER") if a.server == "s3rver" else ("bench", "benchsecret")
    os.environ.update(AWS_ACCESS_KEY_ID=key, AWS_SECRET_ACCESS_KEY=secret,
                      AWS_DEFAULT_REGION="us-east-1")
    # Ray starts its workers at nice 15 (raylet's `worker_niceness`): beside the server and the
    # serial baseline (nice 0), or any other load, they would get a smaller share of the cores.
    os.environ.setdefault("RAY_worker_niceness", "0")
    out = {"server": a.server, "copies": a.copies, "load_avg_start": os.getloadavg()}
    if a.cli:
        out["reference"] = [cli_reference(a.cli, h) for h in a.hours]
        emit("reference", out["reference"])
    # The S3 server in its own process (so its GIL, if any, is not the driver's); it shares
    # the machine's cores with the workers, as the reads are part of what is measured.
    store = tempfile.mkdtemp(prefix="bench-s3-", dir=os.environ.get("BENCH_STORE_DIR"))
    server, url = start_server(a, store)
    proc = psutil.Process(server.pid)
    s3 = boto3.client("s3", endpoint_url=url)
    try:
        for _ in range(150):
            try:
                s3.list_buckets()
                break
            except Exception:
                time.sleep(0.2)
        s3.create_bucket(Bucket="bench")
        t0 = time.perf_counter()
        sizes = [os.path.getsize(h) for h in a.hours]
        # in parallel (moto takes ~10 s of one core per 200 MB PUT); not part of the timing
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(4) as pool:
            list(pool.map(lambda i: s3.upload_file(a.hours[i % len(a.hours)], "bench",
                                                   key_of(i)), range(a.copies)))
        emit("uploaded", {"files": a.copies, "mb_each": [s / 1e6 for s in sizes],
                          "seconds": time.perf_counter() - t0})
        if not a.no_stages:
            out["stages"] = stages(s3, url, proc, a.hours, len(a.hours))
            emit("stages", out["stages"])
        import ray

        runs = {}
        all_cores = sorted(os.sched_getaffinity(0))
        for spec in a.runs.split(","):
            engine, _, rest = spec.partition(":")
            n, _, per_task = rest.partition(":")
            cpus, per_task = int(n or 1), float(per_task or 1)
            if engine not in ("serial", "ray", "threads") or (engine == "serial" and cpus != 1):
                raise SystemExit(f"--runs: {spec!r} is not serial:1, threads:N[:CPUS_PER_TASK] "
                                 "or ray:N[:CPUS_PER_TASK]")
            cores = set(all_cores if a.no_pin else all_cores[:cpus])
            os.sched_setaffinity(0, cores)
            os.sched_setaffinity(server.pid, cores)
            startup = 0.0
            if engine == "ray":
                t0 = time.perf_counter()
                fleet.init_ray(cpus, cpus_per_task=per_task)
                warm_up(cpus, per_task)
                startup = time.perf_counter() - t0
            pl = fleet.plan("s3://bench/raw", "s3://bench/out-" + spec.replace(":", "-"), url,
                            analysis_args=FLAGS)
            server_cpu0, busy0 = cpu_of(proc), busy_core_seconds(cores)
            groups0 = cpu_by_group(server.pid)
            t0 = time.perf_counter()
            res = (fleet.run_serial(pl.tasks) if engine == "serial"
                   else fleet.run_threads(pl.tasks, fleet.tasks_at_once(cpus, per_task))
                   if engine == "threads"
                   else fleet.run_ray(pl.tasks, cpus_per_task=per_task))
            wall = time.perf_counter() - t0
            server_cpu = cpu_of(proc) - server_cpu0
            busy = busy_core_seconds(cores) - busy0
            groups = {g: c - groups0.get(g, 0.0) for g, c in cpu_by_group(server.pid).items()}
            if engine == "ray":
                ray.shutdown()
            os.sched_setaffinity(0, all_cores)
            os.sched_setaffinity(server.pid, all_cores)
            assert all(r["ok"] for r in res), [r for r in res if not r["ok"]][:2]
            rec = sum(r["recorded_s"] for r in res)
            task_cpu = sum(r["cpu_seconds"] for r in res) / len(res)
            run = {"run": spec, "files": len(res), "cpus": cpus, "engine": engine,
                   "cores": sorted(cores), "wall_s": wall, "startup_s": startup,
                   "files_per_s": len(res) / wall, "realtime_factor": rec / wall,
                   "realtime_per_core": rec / wall / cpus,
                   "task_wall_s_mean": sum(r["seconds"] for r in res) / len(res),
                   "task_cpu_s_mean": task_cpu,
                   "server_cpu_s_per_file": server_cpu / len(res),
                   # every busy CPU second of the run's cores (/proc/stat), per file; what the
                   # task and the server do not account for is the engine's own (Ray's
                   # processes, the driver) and anything else on those cores
                   "busy_core_s_per_file": busy / len(res),
                   "other_cpu_s_per_file": (busy - server_cpu) / len(res) - task_cpu,
                   # CPU s per file by process: the driver (serially: the tasks too), Ray's
                   # workers (tasks included), Ray's other processes (raylet, GCS, agents)
                   "cpu_s_per_file_by_process": {g: c / len(res) for g, c in groups.items()},
                   "load_avg_after": os.getloadavg()}
            if cpus != 1:
                for one in (r for r in runs.values() if r["cpus"] == 1):
                    run[f"speedup_vs_{one['run']}"] = run["files_per_s"] / one["files_per_s"]
            runs[spec] = run
            emit("run", run)
        out["runs"] = runs
    finally:
        server.terminate()
        server.wait()
        shutil.rmtree(store, ignore_errors=True)
    summary = {"server": a.server, "pinned": not a.no_pin}
    for spec, r in out.get("runs", {}).items():
        summary[spec] = {k: round(r[k], 3) for k in
                         ("files_per_s", "realtime_factor", "realtime_per_core")}
        for k in r:
            if k.startswith("speedup_vs_"):
                summary[spec][k] = round(r[k], 3)
    if out.get("reference"):
        ref = out["reference"][0]
        summary["cli_analyze"] = {"wall_s": round(ref["wall_s"], 3),
                                  "user_s": round(ref["user_s"], 3),
                                  "realtime_per_core": round(ref["recorded_s"] / ref["user_s"])}
        for spec, r in out.get("runs", {}).items():
            summary[spec]["per_core_vs_cli_analyze"] = round(
                r["realtime_per_core"] / summary["cli_analyze"]["realtime_per_core"], 3)
    summary["load_avg_end"] = os.getloadavg()
    emit("summary", summary)


def warm_up(cpus: int, per_task: float) -> None:
    """As many small Ray tasks at once as the run will have (``cpus / per_task``), each
    importing springride's fleet module and holding its worker for a moment, so that the timed
    run does not pay for starting worker processes (seconds of CPU each, once per cluster; a
    fleet run amortises it)."""
    import ray

    n = fleet.tasks_at_once(cpus, per_task)

    def hold(_):
        time.sleep(1.0)
        return __import__("springride.fleet").__version__

    ray.get([ray.remote(num_cpus=per_task)(hold).remote(i) for i in range(n)])


# ---------------------------------------------------------------- --local


def local_main(a) -> None:
    """The local-folder benchmark (see the module doc)."""
    counts = sorted({int(n) for n in a.files.split(",")})
    cli = a.springride or a.cli or shutil.which("springride")
    if not cli:
        raise SystemExit("--local: give --cli or --springride (the CLI that synths the files)")
    out = {"load_avg_start": os.getloadavg(), "cpus": sorted(os.sched_getaffinity(0))}
    made, distinct = make_hours(cli, a.dir, counts[-1], a.distinct or counts[-1])
    if distinct < (a.distinct or counts[-1]):
        emit("warning", f"disk space for {distinct} distinct files only: the others are hard "
                        "links to them")
    folders = {n: link_folder(a.dir, made[:n]) for n in counts}
    t0 = time.perf_counter()
    for f in made[:distinct]:  # into the page cache (the runs read from it)
        with open(f, "rb") as fh:
            while fh.read(16 << 20):
                pass
    emit("files", {"files": len(made), "distinct": distinct,
                   "mb_each": round(os.path.getsize(made[0]) / 1e6, 1),
                   "counts": counts, "dir": a.dir,
                   "read_all_s": round(time.perf_counter() - t0, 1)})
    if a.cli:
        out["reference"] = cli_reference(a.cli, made[0])
        emit("reference", out["reference"])
    specs = a.local_runs.split(",")
    all_cores = sorted(os.sched_getaffinity(0))
    rows = []
    for rnd in range(a.repeat):
        for n in counts:
            for spec in specs:
                r = local_run(spec, folders[n], n, all_cores, a.dir)
                r["round"] = rnd
                rows.append(r)
                emit("local_run", r)
    summary = {"load_avg_end": os.getloadavg(), "rounds": a.repeat}
    for n in counts:
        by = {}
        for spec in specs:
            rs = [r for r in rows if r["files"] == n and r["run"] == spec]
            walls = [r["user_wall_s"] for r in rs]
            by[spec] = {"user_wall_s_best": round(min(walls), 2),
                        "user_wall_s_mean": round(sum(walls) / len(walls), 2),
                        "startup_s_mean": round(sum(r["startup_s"] for r in rs) / len(rs), 2),
                        "engine": rs[0]["engine"],
                        "realtime_per_core_best": round(max(r["realtime_per_core"] for r in rs)),
                        "busy_core_s_per_file_mean": round(
                            sum(r["busy_core_s_per_file"] for r in rs) / len(rs), 3),
                        "process_cpu_s_per_file_mean": round(
                            sum(r["process_cpu_s_per_file"] for r in rs) / len(rs), 3),
                        "task_cpu_s_per_file_mean": round(
                            sum(r["task_cpu_s_per_file"] for r in rs) / len(rs), 3)}
        for spec, v in by.items():
            for ref in ("serial:1", "ray:1"):
                if ref in by and spec != ref:
                    for k in ("best", "mean"):
                        v[f"speedup_vs_{ref}_{k}"] = round(
                            by[ref][f"user_wall_s_{k}"] / v[f"user_wall_s_{k}"], 3)
        summary[f"{n}_files"] = by
    emit("local_summary", summary)


def make_hours(cli: str, folder: str, n: int, distinct: int) -> tuple:
    """``n`` one-hour recordings under ``folder``: the first ``distinct`` made with ``synth``
    where missing (as many as the free disk space allows with 2 GB to spare), the others hard
    links to them in turn (the same bytes under another name: the same work for ``analyze``,
    no disk, and less page cache). Returns (paths, how many are distinct)."""
    os.makedirs(folder, exist_ok=True)
    paths = [os.path.join(folder, "hours", f"car-{i % 8}", f"hour-{i:03d}.mcap")
             for i in range(n)]
    made = 0
    for i, path in enumerate(paths):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        if made and (i >= distinct or made < i):  # a link (or space ran out before)
            if not os.path.exists(path):
                os.link(paths[i % made], path)
            continue
        if not os.path.exists(path):
            size = os.path.getsize(paths[0]) if made else 250e6
            if shutil.disk_usage(folder).free < size + 2e9:
                if not made:
                    raise SystemExit(f"{folder}: no space for one hour file")
                os.link(paths[i % made], path)
                continue
            tmp = path + ".tmp.mcap"
            subprocess.run([cli, "--log", "error", "synth", "--seconds", "3600",
                            "--seed", str(i + 1), "--road", ["residential", "rural"][i % 2],
                            tmp], check=True, stdout=subprocess.DEVNULL)
            os.replace(tmp, path)
        made += 1
    return paths, made


def link_folder(folder: str, files: list) -> str:
    """A folder of hard links to ``files`` (same names and vehicle folders): the input of the
    runs with ``len(files)`` files."""
    d = os.path.join(folder, f"in-{len(files)}")
    for f in files:
        dst = os.path.join(d, os.path.relpath(f, os.path.join(folder, "hours")))
        if not os.path.exists(dst):
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            os.link(f, dst)
    return d


def local_run(spec: str, folder: str, n: int, all_cores: list, workdir: str) -> dict:
    """One run of the fleet CLI as a user runs it (pinned to its first CPUS cores)."""
    engine, _, rest = spec.partition(":")
    cpus = int(rest or len(all_cores))
    cores = set(all_cores[:cpus])
    out = tempfile.mkdtemp(prefix="out-", dir=workdir)
    cmd = [sys.executable, "-m", "springride.fleet", folder, out, "--json", *FLAGS]
    if engine != "auto":
        cmd += ["--engine", engine, "--num-cpus", str(cpus)]
    busy0 = busy_core_seconds(cores)
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True,
                       preexec_fn=lambda: os.sched_setaffinity(0, cores))
    wall = time.perf_counter() - t0
    busy = busy_core_seconds(cores) - busy0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    # the command's processes and those they waited for (Ray's raylet, GCS and workers when
    # `ray.shutdown` reaps them): CPU that other load on the machine does not add to
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    shutil.rmtree(out, ignore_errors=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {r.returncode}\n{r.stderr[-3000:]}")
    sm = json.loads(r.stdout.strip().splitlines()[-1])
    assert sm["analysed"] == n and not sm["failed"], sm
    rec = sm["recorded_s"]
    return {"run": spec, "files": n, "engine": sm["engine"], "cores": sorted(cores),
            # the user's wall = imports and planning + start-up + the run + exit (Ray's shutdown)
            "user_wall_s": wall, "startup_s": sm["startup_s"],
            "engine_wall_s": sm["wall_s"] - sm["startup_s"],
            "other_s": wall - sm["wall_s"],
            "realtime_factor": rec / wall, "realtime_per_core": rec / wall / len(cores),
            "engine_realtime_per_core": rec / (sm["wall_s"] - sm["startup_s"]) / len(cores),
            "busy_core_s_per_file": busy / n, "process_cpu_s_per_file": cpu / n,
            "task_cpu_s_per_file": sm["task_cpu_s"] / n, "load_avg": os.getloadavg()[0]}


def emit(kind, value):
    print(json.dumps({kind: value}), flush=True)


def key_of(i: int) -> str:
    return f"raw/car-{i % 8}/hour-{i:03d}.mcap"


def busy_core_seconds(cores) -> float:
    """CPU seconds the given cores have spent not idle since boot (``/proc/stat``: user, nice,
    system, irq, softirq, steal)."""
    tick = os.sysconf("SC_CLK_TCK")
    busy = 0
    with open("/proc/stat") as f:
        for line in f:
            name, *fields = line.split()
            if name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cores:
                v = [int(x) for x in fields]
                busy += v[0] + v[1] + v[2] + v[5] + v[6] + v[7]
    return busy / tick


def cpu_by_group(server_pid: int) -> dict:
    """CPU seconds so far of this process, of Ray's worker processes (``ray::…``, the tasks'
    and Ray Data's actors) and of Ray's other processes (raylet, GCS, agents, monitors)."""
    out = {"driver": 0.0, "ray_workers": 0.0, "ray_system": 0.0}
    me = os.getpid()
    for p in psutil.process_iter(["pid", "cmdline"]):
        try:
            if p.pid == server_pid:
                continue
            cl = " ".join(p.info["cmdline"] or [])
            t = p.cpu_times()
            c = t.user + t.system
            if p.pid == me:
                out["driver"] += c
            elif cl.startswith("ray::"):
                out["ray_workers"] += c
            elif "/ray/" in cl or "ray" in cl.split("/")[-1]:
                out["ray_system"] += c
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return out


def cpu_of(proc) -> float:
    t = proc.cpu_times()
    return t.user + t.system + t.children_user + t.children_system


def start_server(a, store):
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    if a.server == "moto":
        cmd = [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)]
    elif a.server == "s3s-fs":
        cmd = [a.s3s_fs_bin, "--host", "127.0.0.1", "--port", str(port),
               "--access-key", os.environ["AWS_ACCESS_KEY_ID"],
               "--secret-key", os.environ["AWS_SECRET_ACCESS_KEY"], store]
    else:
        cmd = [a.s3rver_bin, "--directory", store, "--address", "127.0.0.1",
               "--port", str(port), "--silent"]
    return subprocess.Popen(cmd, **quiet), url


def cli_reference(cli: str, path: str) -> dict:
    """`springride analyze` of one file (JSON to /dev/null): min wall and min user CPU of 3."""
    best = None
    for _ in range(3):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([cli, "--log", "error", "analyze", *FLAGS, "--format", "json", path],
                       check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        run = {"wall_s": wall, "user_s": r1.ru_utime - r0.ru_utime,
               "sys_s": r1.ru_stime - r0.ru_stime}
        best = run if best is None else {k: min(best[k], run[k]) for k in run}
    best.update(input=os.path.basename(path), size_mb=os.path.getsize(path) / 1e6,
                recorded_s=recorded_s(springride.analyze(path, segment="60")))
    return best


def recorded_s(table) -> float:
    """Samples over the sample rate, as the pipeline counts them (`fleet.process_one`)."""
    samples = dict(zip(table.column("segment").to_pylist(), table.column("samples").to_pylist()))
    return sum(samples.values()) / float(table.schema.metadata[b"sample_rate_hz"])


def measure(fn, reps=3):
    """min wall and min CPU (this process) of `reps` calls."""
    best_w = best_c = float("inf")
    for _ in range(reps):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        best_w = min(best_w, time.perf_counter() - t0)
        best_c = min(best_c, time.process_time() - c0)
    return {"wall_s": best_w, "cpu_s": best_c}


def stages(s3, url, proc, hours, n):
    """Where the time of one task goes (each the minimum of three runs)."""
    res = {}
    for i in range(n):
        path, key = hours[i], key_of(i)
        st = {}

        def get_bytes():
            return s3.get_object(Bucket="bench", Key=key)["Body"].read()

        c0 = cpu_of(proc)
        st["get_to_bytes"] = measure(get_bytes)
        st["get_to_bytes"]["server_cpu_s"] = (cpu_of(proc) - c0) / 3

        def get_drain():
            body = s3.get_object(Bucket="bench", Key=key)["Body"]
            while body.read(8 << 20):
                pass

        st["get_drain_8mib_reads"] = measure(get_drain)
        st["analyze_path"] = measure(lambda: springride.analyze(path, segment="60"))
        data = open(path, "rb").read()
        st["analyze_bytes"] = measure(lambda: springride.analyze(data, segment="60"))
        del data

        def stream():
            body = s3.get_object(Bucket="bench", Key=key)["Body"]
            return springride.analyze(body, segment="60")

        c0 = cpu_of(proc)
        st["analyze_s3_stream"] = measure(stream)
        st["analyze_s3_stream"]["server_cpu_s"] = (cpu_of(proc) - c0) / 3
        table = springride.analyze(path, segment="60")
        st["parquet_write"] = measure(lambda: pq.write_table(table, "/dev/null",
                                                             compression="snappy"))
        st["rows"] = table.num_rows
        res[os.path.basename(path)] = st
    return res


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


if __name__ == "__main__":
    main()
