"""Fleet re-analysis: ``analyze`` over every recording under a prefix, one task per file, on a
thread pool in this process, on Ray (or Dask, or serially), results as Parquet partitioned by
design, vehicle and date.

    python -m springride.fleet INPUT OUTPUT [--endpoint-url URL] [--config F] [analysis flags]

INPUT and OUTPUT are ``s3://bucket/prefix`` (``--endpoint-url`` for S3-compatible stores;
credentials as boto3 finds them) or local folders. Every ``.mcap`` under INPUT (recursively)
is one task: an object is streamed into :func:`springride.analyze` (no temporary file), a local
file is read by the Rust reader from its path, and
its long table, with ``design_id``, ``springride_version``, ``input``, ``input_identity``
(the ETag, or size and mtime for a local file) and ``input_size_bytes`` on every row, is
written to

    OUTPUT/design=<id>/vehicle=<vehicle>/date=<YYYY-MM-DD>/<stem>-<key hash>-<identity hash>.parquet

``design`` is :func:`springride.design_id` of the analysis settings; ``vehicle`` and ``date``
come from the recording's metadata (``vehicle``; ``date`` or ``start_time``, else the
recorder's file-name stamp ``_YYYYMMDDTHHMMSSZ_``), ``unknown`` where it has none. A rerun with
the same design skips every input whose output for its identity exists (a changed input is
recomputed and its old output removed). A failing file is reported (and listed in
``OUTPUT/design=<id>/_runs/<time>.json``); the others go on. Exit status: 0, or 2 when some
file failed.

``--engine auto`` (the default) chooses by the job: Ray when a cluster address is given
(``--ray-address`` or ``RAY_ADDRESS``: more machines than this one), serially for a single
file, else threads in this process, as many as Ray would run tasks at once (the analysis
releases the GIL, so they use every core, with no start-up: a local Ray cluster takes 5-6 s to
start on two idle cores, and costs ~0.1 CPU s per file of its own). It prints which and why.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import re
import sys
import threading
import time
from array import array
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, Iterable, Optional

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

import pyarrow as pa
import pyarrow.parquet as pq

import springride

RECORDING_SUFFIXES = (".mcap",)
STAMP = re.compile(r"_(\d{4})(\d{2})(\d{2})T\d{6}Z(?:_|\.|$)")
ISO_DATE = re.compile(r"^(\d{4})-(\d{2})-(\d{2})")


# ---------------------------------------------------------------- stores


@dataclass(frozen=True)
class Location:
    """A place in a store: ``s3`` (bucket + key prefix) or ``file`` (a folder)."""

    scheme: str
    bucket: str
    prefix: str

    @staticmethod
    def parse(url: str) -> "Location":
        if url.startswith("s3://"):
            rest = url[5:]
            bucket, _, prefix = rest.partition("/")
            if not bucket:
                raise ValueError(f"{url}: no bucket")
            return Location("s3", bucket, prefix.strip("/"))
        if "://" in url and not url.startswith("file://"):
            raise ValueError(f"{url}: only s3:// URLs and local folders are supported")
        path = url[7:] if url.startswith("file://") else url
        return Location("file", "", str(Path(path).resolve()))

    def join(self, *parts: str) -> "Location":
        prefix = "/".join(p.strip("/") for p in (self.prefix, *parts) if p)
        if self.scheme == "file":
            prefix = "/" + prefix.lstrip("/")
        return Location(self.scheme, self.bucket, prefix)

    def url(self) -> str:
        return f"s3://{self.bucket}/{self.prefix}" if self.scheme == "s3" else self.prefix


_clients: dict = {}
_clients_lock = threading.Lock()


def s3_client(endpoint_url: Optional[str]):
    """A boto3 S3 client (one per process and endpoint, shared by its threads: a client is
    thread-safe, its creation is not), with standard retries and a connection per thread of
    ``run_threads``."""
    key = endpoint_url or ""
    with _clients_lock:
        if key not in _clients:
            import boto3
            from botocore.config import Config

            _clients[key] = boto3.session.Session().client(
                "s3",
                endpoint_url=endpoint_url,
                config=Config(retries={"max_attempts": 5, "mode": "standard"},
                              max_pool_connections=max(10, 2 * (os.cpu_count() or 1))),
            )
        return _clients[key]


@dataclass(frozen=True)
class Entry:
    """One listed object: its key (or path), size, and identity (ETag, or size:mtime_ns)."""

    key: str
    size: int
    identity: str


def list_entries(loc: Location, endpoint_url: Optional[str], suffixes=None) -> list[Entry]:
    """Every object under ``loc`` (recursively) whose name ends in one of ``suffixes``."""
    out = []
    if loc.scheme == "s3":
        s3 = s3_client(endpoint_url)
        prefix = loc.prefix + "/" if loc.prefix else ""
        for page in s3.get_paginator("list_objects_v2").paginate(Bucket=loc.bucket, Prefix=prefix):
            for o in page.get("Contents", []):
                if suffixes is None or o["Key"].lower().endswith(suffixes):
                    out.append(Entry(o["Key"], o["Size"], o["ETag"].strip('"')))
    else:
        root = Path(loc.prefix)
        if root.is_dir():
            for p in sorted(root.rglob("*")):
                if p.is_file() and (suffixes is None or p.name.lower().endswith(suffixes)):
                    st = p.stat()
                    out.append(Entry(str(p), st.st_size, f"{st.st_size}:{st.st_mtime_ns}"))
    return sorted(out, key=lambda e: e.key)


def open_stream(loc: Location, key: str, endpoint_url: Optional[str]):
    """A binary stream of one object (an S3 GET response body is read as it arrives)."""
    if loc.scheme == "s3":
        return s3_client(endpoint_url).get_object(Bucket=loc.bucket, Key=key)["Body"]
    return open(key, "rb")


def put_bytes(loc: Location, key: str, data: bytes, endpoint_url: Optional[str]) -> None:
    if loc.scheme == "s3":
        s3_client(endpoint_url).put_object(Bucket=loc.bucket, Key=key, Body=data)
    else:
        p = Path(key)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(f".{p.name}.tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, p)


def delete(loc: Location, key: str, endpoint_url: Optional[str]) -> None:
    if loc.scheme == "s3":
        s3_client(endpoint_url).delete_object(Bucket=loc.bucket, Key=key)
    else:
        Path(key).unlink(missing_ok=True)


# ---------------------------------------------------------------- tasks


def _h(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _part(value: Optional[str]) -> str:
    """A partition value safe in a path (``unknown`` when missing)."""
    if not value:
        return "unknown"
    return re.sub(r"[^A-Za-z0-9._-]", "_", value)[:64]


def date_of(metadata: dict, name: str) -> Optional[str]:
    """The recording's date: metadata ``date`` / ``start_time``, else the recorder's file-name
    stamp (``vehicle_YYYYMMDDTHHMMSSZ_000.mcap``)."""
    for k in ("date", "start_time", "started_at"):
        m = ISO_DATE.match(metadata.get(k, ""))
        if m:
            return "-".join(m.groups())
    m = STAMP.search(PurePosixPath(name).name)
    return "-".join(m.groups()) if m else None


def output_name(key: str, identity: str) -> str:
    """``<stem>-<key hash>-<identity hash>.parquet``: the key hash finds an input's earlier
    output, the identity hash tells whether it is current."""
    stem = _part(PurePosixPath(key).stem)
    return f"{stem}-{_h(key)}-{_h(identity)}.parquet"


def constant_column(value, n: int) -> pa.Array:
    """``n`` copies of a ``str`` (Utf8) or ``int`` (Int64), built from buffers: ``pa.array``
    of Python objects imports pandas on its first call (pyarrow checks for pandas types),
    0.4-0.5 CPU s once in every process that runs tasks, a Ray worker's or this one."""
    if isinstance(value, str):
        b = value.encode()
        offsets = array("i", range(0, len(b) * (n + 1), len(b))) if b else array("i", [0] * (n + 1))
        return pa.StringArray.from_buffers(n, pa.py_buffer(offsets), pa.py_buffer(b * n))
    return pa.Array.from_buffers(pa.int64(), n, [None, pa.py_buffer(array("q", [value]) * n)])


def process_one(task: dict) -> dict:
    """Analyse one recording and write its Parquet; never raises (a failure is returned)."""
    # this thread's CPU (the analysis runs in the calling thread; threads share the process)
    t0, c0 = time.perf_counter(), time.thread_time()
    inp = Location(**task["input"])
    out = Location(**task["output"])
    endpoint = task.get("endpoint_url")
    status = {"input": task["key"], "ok": False, "rows": 0, "output": "", "error": "",
              "seconds": 0.0, "cpu_seconds": 0.0, "samples": 0, "recorded_s": 0.0}
    try:
        kw = dict(label=PurePosixPath(task["key"]).stem, strict=task.get("strict") or None,
                  **({"sample_rate_hz": task["settings"].get("sample_rate_hz"),
                      "force_sample_rate": True} if task.get("force_sample_rate") else {}))
        if inp.scheme == "file":
            # by path: Rust reads the file itself (no Python read() per MiB, no GIL)
            table = springride.analyze(task["key"], task["settings"], **kw)
        else:
            stream = open_stream(inp, task["key"], endpoint)
            try:
                table = springride.analyze(stream, task["settings"], **kw)
            finally:
                stream.close()
        md = springride.recording_metadata(table)
        vehicle, date = _part(md.get("vehicle")), _part(date_of(md, task["key"]))
        n = table.num_rows
        extra = {
            "design_id": constant_column(task["design"], n),
            "springride_version": constant_column(springride.__version__, n),
            "input": constant_column(
                inp.join(task["rel"]).url() if inp.scheme == "s3" else task["key"], n),
            "input_identity": constant_column(task["identity"], n),
            "input_size_bytes": constant_column(int(task["size"]), n),
        }
        for name, col in extra.items():
            table = table.append_column(name, col)
        sink = io.BytesIO()
        pq.write_table(table, sink, compression="snappy")
        key = out.join(f"design={task['design']}", f"vehicle={vehicle}", f"date={date}",
                       output_name(task["key"], task["identity"])).prefix
        put_bytes(out, key, sink.getvalue(), endpoint)
        for stale in task.get("stale", []):
            delete(out, stale, endpoint)
        samples = table.column("samples").to_pylist() if n else []
        segs = table.column("segment").to_pylist() if n else []
        status.update(ok=True, rows=n, output=key,
                      samples=int(sum(dict(zip(segs, samples)).values())))
        fs = float((table.schema.metadata or {}).get(b"sample_rate_hz", b"0") or 0)
        if fs > 0:
            status["recorded_s"] = status["samples"] / fs
    except Exception as e:  # one file's failure is reported, the run goes on
        status["error"] = f"{type(e).__name__}: {e}"
    status["seconds"] = time.perf_counter() - t0
    status["cpu_seconds"] = time.thread_time() - c0
    return status


@dataclass
class Plan:
    design: str
    settings: str
    tasks: list
    skipped: list


def plan(input_url: str, output_url: str, endpoint_url: Optional[str] = None,
         config: Any = None, analysis_args: Iterable[str] = (), **overrides: Any) -> Plan:
    """List the inputs and the outputs already there; one task per input not yet done."""
    inp, out = Location.parse(input_url), Location.parse(output_url)
    given = {**springride.overrides_from_args(analysis_args), **overrides}
    cfg_path, cfg_json = springride._config_args(config)
    settings = springride._native.settings(cfg_path, cfg_json, given)
    design = hashlib.sha256(settings.encode()).hexdigest()[:16]
    # The workers get the effective settings themselves (no config file needed on them).
    effective = tomllib.loads(settings)
    done: dict[str, list[str]] = {}
    design_loc = out.join(f"design={design}")
    for e in list_entries(design_loc, endpoint_url, (".parquet",)):
        name = PurePosixPath(e.key).name
        parts = name[: -len(".parquet")].rsplit("-", 2)
        if len(parts) == 3:
            done.setdefault(parts[1], []).append(e.key)
    tasks, skipped = [], []
    for e in list_entries(inp, endpoint_url, RECORDING_SUFFIXES):
        keyhash, idhash = _h(e.key), _h(e.identity)
        existing = done.get(keyhash, [])
        if any(PurePosixPath(k).name.endswith(f"-{keyhash}-{idhash}.parquet") for k in existing):
            skipped.append(e.key)
            continue
        rel = e.key[len(inp.prefix):].lstrip("/") if e.key.startswith(inp.prefix) else e.key
        tasks.append({
            "input": inp.__dict__, "output": out.__dict__, "endpoint_url": endpoint_url,
            "key": e.key, "rel": rel, "size": e.size, "identity": e.identity,
            "design": design, "settings": effective, "stale": existing,
            # the flags that are not settings (they do not change the design's numbers)
            "strict": bool(given.get("strict")),
            "force_sample_rate": bool(given.get("force_sample_rate")),
        })
    put_bytes(out, design_loc.join("_settings.toml").prefix, settings.encode(), endpoint_url)
    return Plan(design, settings, tasks, skipped)


# ---------------------------------------------------------------- engines


def cpus_per_task_problem(cpus_per_task: float) -> Optional[str]:
    """Why ``cpus_per_task`` cannot be used (it must be > 0; NaN is not), or None."""
    return None if cpus_per_task > 0 else f"must be > 0, not {cpus_per_task}"


def default_cpus_per_task(input_url: str) -> float:
    """CPUs per file task when none is given: 0.5 for an object store (two tasks per CPU: one
    analyses while the other's GET waits for its first byte, 0.12 s for a 200 MB object from
    moto, or streams slower than the analysis's ~300 MB/s, 50-100 MB/s from S3), 1 for a local
    folder (reads keep up, and two analyses sharing a core cost ~5 % more CPU each)."""
    return 0.5 if Location.parse(input_url).scheme == "s3" else 1.0


def tasks_at_once(cpus: float, cpus_per_task: float) -> int:
    """How many tasks of ``cpus_per_task`` CPUs Ray runs at once on ``cpus`` CPUs (at least
    one)."""
    return max(1, int(cpus / cpus_per_task + 1e-9))


def init_ray(num_cpus: Optional[int] = None, address: Optional[str] = None,
             cpus_per_task: float = 1.0) -> None:
    """Connect to the Ray cluster at ``address``, or start a local one with ``num_cpus`` CPUs
    (all when None); nothing if Ray is already initialised. A local cluster keeps as many idle
    workers as tasks run at once: Ray's raylet keeps one per CPU (``num_workers_soft_limit``)
    and kills the others after a second idle, so with ``cpus_per_task`` below 1 the next tasks
    would start new worker processes (their imports alone, ray, pyarrow, springride and
    boto3, take 1.7-1.9 CPU s)."""
    import ray

    if ray.is_initialized():
        return
    kw = {}
    if address is None:
        at_once = tasks_at_once(num_cpus or os.cpu_count() or 1, cpus_per_task)
        kw["_system_config"] = {"num_workers_soft_limit": at_once}
    ray.init(address=address, num_cpus=num_cpus, include_dashboard=False,
             log_to_driver=False, **kw)


def run_ray(tasks: list, num_cpus: Optional[int] = None, address: Optional[str] = None,
            cpus_per_task: float = 1.0, progress: Optional["Progress"] = None) -> list:
    """One Ray task per file (``ray.remote`` of :func:`process_one`, ``cpus_per_task`` CPUs
    each), results in task order. ``cpus_per_task`` below 1 runs more tasks than CPUs at once
    (0.5: two per CPU), which keeps the cores busy when object-store reads are slower than the
    analysis. Plain tasks, not Ray Data: a file is one task either way, and Ray Data's
    streaming executor, its actors and its blocks in the object store cost the driver and the
    workers CPU per file (and its import, each worker's start-up) for nothing a file needs."""
    problem = cpus_per_task_problem(cpus_per_task)
    if problem:
        raise ValueError(f"cpus_per_task {problem}")
    if not tasks:  # nothing to start a cluster for
        return []
    import ray

    init_ray(num_cpus, address, cpus_per_task)
    remote = ray.remote(num_cpus=cpus_per_task)(process_one)
    refs = [remote.remote(t) for t in tasks]
    index = {r: i for i, r in enumerate(refs)}
    out: list = [None] * len(tasks)
    pending = refs
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for r in done:
            out[index[r]] = ray.get(r)
            if progress is not None:
                progress.done(out[index[r]])
    return out


def process_row(row: dict) -> dict:
    """A Ray Data map function of one task, JSON in a row (the pipeline ran on Ray Data before
    it ran plain tasks; kept for code that maps over its own dataset of tasks). A module-level
    function of this importable module, so Ray pickles it by reference (never by value with
    the module's boto3 clients, as it would a function of ``__main__``)."""
    return process_one(json.loads(row["task"]))


def run_dask(tasks: list, client=None, progress: Optional["Progress"] = None) -> list:
    """The same task function on a Dask cluster (a ``LocalCluster`` when none is given)."""
    from dask.distributed import Client, LocalCluster, as_completed

    own = client is None
    if own:
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(process_one, tasks, pure=False)
        if progress is not None:
            for f in as_completed(futures):
                progress.done(f.result())
        return client.gather(futures)
    finally:
        if own:
            client.close()
            cluster.close()


def run_threads(tasks: list, workers: int, progress: Optional["Progress"] = None) -> list:
    """The tasks on ``workers`` threads of this process, results in task order. The analysis
    releases the GIL (``springride.analyze`` runs in Rust, a local file read by path), so the
    threads use as many cores with no start-up and nothing of their own per file; what holds
    the GIL per file is the Parquet table's few columns and, for an object store, botocore's
    ``read`` of each MiB (~0.06 CPU s per 200 MB object)."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    out: list = [None] * len(tasks)
    pool = ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="springride-fleet")
    try:
        futures = {pool.submit(process_one, t): i for i, t in enumerate(tasks)}
        for f in as_completed(futures):
            out[futures[f]] = f.result()
            if progress is not None:
                progress.done(out[futures[f]])
    except BaseException:  # Ctrl-C: the files being analysed finish, the others do not start
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return out


# Ray's cost on one machine (2 idle cores, Ray 2.61): `ray.init` of a local cluster and its
# workers' first imports, 5.6-5.8 s (13 s on one core), and ~0.1 CPU s per file of its own;
# a thread pool has neither. Ray wins only with more cores than this machine's.
RAY_LOCAL_STARTUP_S = 5.7


def ray_address_given(address: Optional[str]) -> Optional[str]:
    """The Ray cluster the run would join: ``--ray-address``, else ``RAY_ADDRESS`` (as
    ``ray.init`` reads it), else None (a local cluster would be started)."""
    return address or os.environ.get("RAY_ADDRESS") or None


def choose_engine(n_tasks: int, cpus: int, ray_address: Optional[str] = None,
                  cpus_per_task: float = 1.0) -> tuple[str, str]:
    """``--engine auto``: ``(engine, why)``. Ray on a cluster given by address (it has more
    cores than this machine); otherwise nothing to start: serially for at most one file,
    threads in this process for more (a local Ray cluster would do the same work on the same
    cores after RAY_LOCAL_STARTUP_S of start-up, and spend ~0.1 CPU s per file besides)."""
    address = ray_address_given(ray_address)
    if address:
        return "ray", f"a Ray cluster is given ({address})"
    if n_tasks <= 1:
        return "serial", f"{n_tasks} file{'' if n_tasks == 1 else 's'} to analyse, nothing to run in parallel"
    at_once = min(n_tasks, tasks_at_once(cpus, cpus_per_task))
    return "threads", (f"{n_tasks} files on this machine's {cpus} CPU{'s' if cpus != 1 else ''}: "
                       f"{at_once} threads in this process, no start-up (a local Ray cluster "
                       f"takes ~{RAY_LOCAL_STARTUP_S:.0f} s to start; give --ray-address to use "
                       f"a cluster, or --engine ray)")


def local_cpus() -> int:
    """The CPUs this process may run on (its affinity mask, as ``taskset`` sets it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def run_serial(tasks: list, progress: Optional["Progress"] = None) -> list:
    """All tasks one after the other in this process (one core: the baseline)."""
    out = []
    for t in tasks:
        out.append(process_one(t))
        if progress is not None:
            progress.done(out[-1])
    return out


class Progress:
    """Files done / total, rate (files/s, and recorded time / wall time: × real time) and
    errors, on ``stream`` (stderr): one line rewritten in place on a terminal (at most every
    ``tty_every_s``), plain lines on anything else (a log: at most every ``every_s``, and the
    last one always)."""

    def __init__(self, total: int, stream=None, every_s: float = 10.0,
                 tty_every_s: float = 0.2, clock=time.perf_counter):
        self.total, self.files, self.errors, self.recorded_s = total, 0, 0, 0.0
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.every_s = tty_every_s if self.tty else every_s
        self.clock = clock
        self.t0 = clock()
        self.shown_at: Optional[float] = None

    def elapsed_s(self) -> float:
        return self.clock() - self.t0

    def fields(self) -> dict:
        """The progress as the run summary has it."""
        wall = self.elapsed_s()
        return {"files_done": self.files, "files_total": self.total, "errors": self.errors,
                "files_per_s": self.files / wall if wall > 0 else 0.0,
                "realtime_factor": self.recorded_s / wall if wall > 0 else 0.0}

    def line(self) -> str:
        f = self.fields()
        return (f"{f['files_done']}/{f['files_total']} files, {f['files_per_s']:.2f} files/s, "
                f"{f['realtime_factor']:.0f}x real time, {f['errors']} errors")

    def done(self, result: dict) -> None:
        """One file finished (``process_one``'s status)."""
        self.files += 1
        if result.get("ok"):
            self.recorded_s += result.get("recorded_s", 0.0)
        else:
            self.errors += 1
        now = self.clock()
        if (self.files == self.total or self.shown_at is None
                or now - self.shown_at >= self.every_s):
            self.shown_at = now
            self.show(final=self.files == self.total)

    def show(self, final: bool = False) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K" + self.line() + ("\n" if final else ""))
        else:
            self.stream.write(f"progress: {self.line()}\n")
        self.stream.flush()


def main(argv: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(
        prog="springride-fleet",
        description="Re-analyse every recording under INPUT, one task per file, into "
                    "Parquet under OUTPUT (partitioned by design, vehicle and date), on "
                    "threads in this process or on Ray (--engine auto chooses; see --engine). "
                    "Other options are the analysis flags of `springride analyze` "
                    "(e.g. --segment whole --stiffness-n-per-mm 14:32:2).",
    )
    p.add_argument("input", metavar="INPUT", help="s3://bucket/prefix or a local folder")
    p.add_argument("output", metavar="OUTPUT", help="s3://bucket/prefix or a local folder")
    p.add_argument("--endpoint-url", help="S3-compatible endpoint (e.g. http://127.0.0.1:9000)")
    p.add_argument("--config", help="TOML config (its [analysis] table)")
    p.add_argument("--engine", choices=["auto", "threads", "ray", "dask", "serial"],
                   default="auto",
                   help="auto (the default): ray when a cluster is given (--ray-address or "
                        "RAY_ADDRESS), serial for one file, else threads (this process, every "
                        "CPU, no start-up: faster than a local Ray cluster on one machine, "
                        "which takes seconds to start); it prints which and why")
    p.add_argument("--num-cpus", type=int,
                   help="CPUs to use on this machine: a local Ray cluster's, or the threads' "
                        "(default: all this process may use)")
    p.add_argument("--ray-address", help="Ray: address of an existing cluster")
    p.add_argument("--cpus-per-task", type=float, metavar="CPUS",
                   help="CPUs per file task, Ray's reservation or threads' share (default: "
                        "0.5 for an s3:// INPUT, two tasks per CPU, so that a core is not idle "
                        "while a GET waits for its first byte or streams slower than the "
                        "analysis; 1 for a folder)")
    p.add_argument("--json", action="store_true", help="print the run summary as JSON")
    args, analysis_args = p.parse_known_args(argv)
    problem = None if args.cpus_per_task is None else cpus_per_task_problem(args.cpus_per_task)
    if problem:  # before planning: nothing is listed or written
        print(f"error: --cpus-per-task: {problem}", file=sys.stderr)
        return 1
    if args.num_cpus is not None and args.num_cpus < 1:
        print(f"error: --num-cpus: must be >= 1, not {args.num_cpus}", file=sys.stderr)
        return 1
    try:
        pl = plan(args.input, args.output, args.endpoint_url, args.config, analysis_args)
    except Exception as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    per_task = (args.cpus_per_task if args.cpus_per_task is not None
                else default_cpus_per_task(args.input))
    cpus = args.num_cpus or local_cpus()
    engine, why = args.engine, "asked for"
    if engine == "auto":
        engine, why = choose_engine(len(pl.tasks), cpus, args.ray_address, per_task)
    print(f"engine: {engine} ({why})", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    progress = Progress(len(pl.tasks))
    startup = 0.0  # part of wall_s: Ray's start-up (a local cluster's, or joining one)
    if engine == "ray" and pl.tasks:
        init_ray(args.num_cpus, args.ray_address, per_task)
        startup = time.perf_counter() - t0
    if engine == "ray":
        results = run_ray(pl.tasks, args.num_cpus, args.ray_address, per_task, progress)
    elif engine == "dask":
        results = run_dask(pl.tasks, progress=progress)
    elif engine == "threads":
        results = run_threads(pl.tasks, tasks_at_once(cpus, per_task), progress)
    else:
        results = run_serial(pl.tasks, progress)
    wall = time.perf_counter() - t0
    failed = [r for r in results if not r["ok"]]
    recorded = sum(r["recorded_s"] for r in results if r["ok"])
    summary = {
        "design": pl.design, "engine": engine, "engine_asked": args.engine,
        "engine_reason": why,
        **({"cpus_per_task": per_task} if engine in ("ray", "threads") else {}),
        **({"threads": tasks_at_once(cpus, per_task)} if engine == "threads" else {}),
        "inputs": len(pl.tasks) + len(pl.skipped),
        "analysed": len(results) - len(failed), "skipped": len(pl.skipped),
        "failed": [{"input": r["input"], "error": r["error"]} for r in failed],
        "rows": sum(r["rows"] for r in results), "wall_s": wall, "startup_s": startup,
        "recorded_s": recorded, "realtime_factor": recorded / wall if wall > 0 else 0.0,
        "task_cpu_s": sum(r["cpu_seconds"] for r in results),
        "progress": progress.fields(),
    }
    out = Location.parse(args.output)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    put_bytes(out, out.join(f"design={pl.design}", "_runs", f"{stamp}.json").prefix,
              json.dumps({**summary, "results": results}, indent=1).encode(), args.endpoint_url)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"design {pl.design}: {summary['analysed']} analysed, {summary['skipped']} "
              f"skipped (done), {len(failed)} failed, {summary['rows']} rows, "
              f"{wall:.1f} s ({summary['realtime_factor']:.0f}x real time), engine {engine}"
              + (f" ({startup:.1f} s of it Ray's start-up)" if startup else ""))
        for f in failed:
            print(f"  FAILED {f['input']}: {f['error']}", file=sys.stderr)
    return 2 if failed else 0


if __name__ == "__main__":
    # `python -m springride.fleet`: this file runs as `__main__`, whose functions Ray would
    # pickle by value (with the boto3 client cache: "cannot pickle 'SSLContext' object").
    # Run the importable module's `main` instead: nothing of `__main__` reaches a worker.
    from springride import fleet as _fleet

    sys.exit(_fleet.main())
