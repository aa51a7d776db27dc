"""The fleet pipeline end to end: recordings in an S3-compatible store (moto on loopback), Ray
local with 2 CPUs, Parquet written back to the store and compared with the CLI; a rerun skips
everything done; the same task function under Dask's LocalCluster; the CLI on a one-CPU Ray
cluster; a local Ray cluster keeps a worker per concurrent task; `--engine auto`'s choice;
every engine writes the same Parquet files."""

import io
import json
import math
import os
import subprocess
import sys
from pathlib import PurePosixPath

import boto3
import duckdb
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import springride
from springride import fleet
from conftest import FIXTURES, assert_table_matches_cli, cli_json, copy_as

FLAGS = ["--segment", "20", "--stiffness-n-per-mm", "14,20,26,32"]
EXTRA = ["design_id", "springride_version", "input", "input_identity", "input_size_bytes"]


def fleet_layout():
    """Eight copies of the two fixtures: vehicle folders, recorder-style names (dated)."""
    out = {}
    for i in range(8):
        name = ["residential", "rural"][i % 2]
        key = f"raw/car-{i // 2}/{name}_2026010{1 + i // 4}T0800{i:02d}Z_000.mcap"
        out[key] = FIXTURES / f"{name}.mcap"
    return out


@pytest.fixture(scope="module")
def cli_reference(tmp_path_factory):
    """The CLI's JSON per input, run on a local copy named as the key (the label is the
    file stem)."""
    d = tmp_path_factory.mktemp("ref")
    return {key: cli_json(copy_as(src, d / PurePosixPath(key).name), *FLAGS)
            for key, src in fleet_layout().items()}


def read_outputs_s3(s3, bucket, prefix):
    objs = s3.list_objects_v2(Bucket=bucket, Prefix=prefix).get("Contents", [])
    tables = {}
    for o in objs:
        if o["Key"].endswith(".parquet"):
            body = s3.get_object(Bucket=bucket, Key=o["Key"])["Body"].read()
            tables[o["Key"]] = pq.read_table(io.BytesIO(body))
    return tables, {o["Key"]: o["ETag"] for o in objs}


def check_outputs(tables, cli_reference, design):
    by_input = {}
    for key, t in tables.items():
        parts = dict(p.split("=", 1) for p in PurePosixPath(key).parts if "=" in p)
        assert parts["design"] == design
        src = t.column("input")[0].as_py()
        rel = src.split("/", 3)[3] if src.startswith("s3://") else src
        by_input[rel] = t
        assert parts["vehicle"] == "synthetic"  # the fixtures' metadata
        stamp = PurePosixPath(rel).name.split("_")[1]
        assert parts["date"] == f"{stamp[:4]}-{stamp[4:6]}-{stamp[6:8]}"
        assert set(t.column("design_id").to_pylist()) == {design}
        assert set(t.column("springride_version").to_pylist()) == {springride.__version__}
        assert len(set(t.column("input_identity").to_pylist())) == 1
    assert sorted(by_input) == sorted(cli_reference)
    for rel, t in by_input.items():
        assert_table_matches_cli(t.drop_columns(EXTRA), cli_reference[rel])
    return by_input


def test_ray_pipeline_on_s3_then_rerun_skips(moto_server, cli_reference, tmp_path, capsys):
    s3 = boto3.client("s3", endpoint_url=moto_server)
    s3.create_bucket(Bucket="fleet")
    for key, src in fleet_layout().items():
        s3.upload_file(str(src), "fleet", key)
    s3.put_object(Bucket="fleet", Key="raw/car-9/broken.mcap", Body=b"not an MCAP recording")
    s3.put_object(Bucket="fleet", Key="raw/notes.txt", Body=b"not a recording")
    argv = ["s3://fleet/raw", "s3://fleet/results", "--endpoint-url", moto_server,
            "--engine", "ray", "--num-cpus", "2", "--json", *FLAGS]
    assert fleet.main(argv) == 2  # the broken file failed, the others ran
    import json
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    design = springride.design_id(segment=20, stiffness_n_per_mm=[14, 20, 26, 32])
    assert summary["design"] == design
    assert summary["cpus_per_task"] == 0.5  # the default for an s3:// input
    assert summary["analysed"] == 8 and summary["skipped"] == 0
    assert [f["input"] for f in summary["failed"]] == ["raw/car-9/broken.mcap"]
    assert "not an MCAP file" in summary["failed"][0]["error"]
    tables, etags = read_outputs_s3(s3, "fleet", "results/")
    by_input = check_outputs(tables, cli_reference, design)
    assert any(k.endswith("_settings.toml") for k in etags)
    assert any("/_runs/" in k for k in etags)

    # rerun: nothing recomputed, nothing rewritten
    assert fleet.main(argv) == 2
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert again["analysed"] == 0 and again["skipped"] == 8
    _, etags2 = read_outputs_s3(s3, "fleet", "results/")
    for k, e in etags.items():
        if k.endswith(".parquet"):
            assert etags2[k] == e

    # a changed input (new content, new ETag) is recomputed and its old output replaced
    changed = "raw/car-0/residential_20260101T080000Z_000.mcap"
    s3.upload_file(str(FIXTURES / "rural.mcap"), "fleet", changed)
    assert fleet.main(argv) == 2
    third = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert third["analysed"] == 1 and third["skipped"] == 7
    tables3, _ = read_outputs_s3(s3, "fleet", "results/")
    assert len(tables3) == 8  # still one output per input
    ref = dict(cli_reference)
    ref[changed] = cli_json(copy_as(FIXTURES / "rural.mcap", tmp_path / PurePosixPath(changed).name),
                            *FLAGS)
    check_outputs(tables3, ref, design)
    cli_reference = ref

    # Table 2 of the fleet with DuckDB (the README's query) over the store's Parquet
    local = tmp_path / "results"
    for key, t in tables3.items():
        p = local / key
        p.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(t, p)
    q = f"""
        SELECT label, stiffness_n_per_mm,
               sqrt(sum(aw_mps2 * aw_mps2 * samples) / sum(samples)) AS aw_mps2,
               1 / sum(damage) AS blocks_to_failure
        FROM read_parquet('{local}/**/*.parquet', hive_partitioning = true)
        WHERE design = '{design}' AND evaluated
        GROUP BY label, stiffness_n_per_mm ORDER BY label, stiffness_n_per_mm"""
    got = duckdb.connect().execute(q).fetchall()
    # reference: the same aggregation of the CLI's JSON in Python (sample-weighted a_w², Miner)
    acc = {}
    for rel, segs in cli_reference.items():
        for s in segs:
            for v in s["variants"]:
                a = acc.setdefault((s["label"], v["stiffness_n_per_mm"]), [0.0, 0, 0.0])
                a[0] += v["aw_mps2"] ** 2 * s["samples"]
                a[1] += s["samples"]
                a[2] += v["damage"]
    want = [(k[0], k[1], math.sqrt(a[0] / a[1]), 1 / a[2]) for k, a in sorted(acc.items())]
    labels = {r[0] for r in got}
    assert len(got) == len(want) == len(labels) * 4
    for g, w in zip(got, want):
        assert g[:2] == w[:2]
        assert g[2] == pytest.approx(w[2], rel=1e-12)
        assert g[3] == pytest.approx(w[3], rel=1e-12)


def test_dask_local_cluster_runs_the_same_tasks(tmp_path, cli_reference):
    src = tmp_path / "in"
    for key, f in list(fleet_layout().items())[:4]:
        copy_as(f, src / key)
    out = tmp_path / "out"
    pl = fleet.plan(str(src), str(out), analysis_args=FLAGS)
    assert len(pl.tasks) == 4
    results = fleet.run_dask(pl.tasks)
    assert all(r["ok"] for r in results), results
    tables = {str(p.relative_to(out)): pq.read_table(p) for p in out.rglob("*.parquet")}
    assert len(tables) == 4
    for key, t in tables.items():
        rel = str(PurePosixPath(t.column("input")[0].as_py()).relative_to(src))
        assert_table_matches_cli(t.drop_columns(EXTRA), cli_reference[rel])
        ident = t.column("input_identity")[0].as_py()
        size = (src / rel).stat().st_size
        assert ident.startswith(f"{size}:") and t.column("input_size_bytes")[0].as_py() == size
    # the local-folder rerun skips them all
    assert fleet.plan(str(src), str(out), analysis_args=FLAGS).tasks == []


def test_fleet_cli_on_a_one_cpu_ray_cluster(tmp_path, cli_reference):
    """`springride-fleet --engine ray --num-cpus 1` on a local folder, in its own process (its
    own Ray local cluster of one CPU): every task runs (an earlier round saw Ray Data leave the
    map task unscheduled on one CPU; a stall fails here by the timeout instead of hanging
    CI)."""
    src = tmp_path / "in"
    keys = list(fleet_layout())[:2]
    for key in keys:
        copy_as(fleet_layout()[key], src / key)
    out = tmp_path / "out"
    env = dict(os.environ, RAY_worker_niceness="0")
    r = subprocess.run([sys.executable, "-m", "springride.fleet", str(src), str(out),
                        "--engine", "ray", "--num-cpus", "1", "--json", *FLAGS],
                       capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["engine"] == "ray" and summary["analysed"] == 2 and not summary["failed"]
    assert summary["cpus_per_task"] == 1.0  # the default for a local folder
    assert "engine: ray (asked for)" in r.stderr
    assert 0 < summary["startup_s"] < summary["wall_s"]  # Ray's start-up, part of the wall
    tables = [pq.read_table(p) for p in out.rglob("*.parquet")]
    assert len(tables) == 2
    for t in tables:
        rel = str(PurePosixPath(t.column("input")[0].as_py()).relative_to(src))
        assert_table_matches_cli(t.drop_columns(EXTRA), cli_reference[rel])


def test_fleet_cli_rejects_a_bad_cpus_per_task(tmp_path, capsys):
    assert fleet.main([str(tmp_path), str(tmp_path / "out"), "--cpus-per-task", "0"]) == 1
    assert "--cpus-per-task: must be > 0" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing planned, nothing written


KEEPS_WORKERS = """
import json, os, sys, time
import psutil
import ray
from springride import fleet

fleet.init_ray(2, cpus_per_task=0.5)
barrier = sys.argv[1]


def hold(i):
    # all four at once, each in its own worker (Ray would otherwise run a task on a worker
    # freed by another before starting a new one)
    open(os.path.join(barrier, str(os.getpid())), "w").close()
    t0 = time.time()
    while len(os.listdir(barrier)) < 4 and time.time() - t0 < 120:
        time.sleep(0.05)
    return os.getpid()


task = ray.remote(num_cpus=0.5)(hold)  # as fleet.run_ray runs its tasks
ran = sorted(set(ray.get([task.remote(i) for i in range(4)])))
time.sleep(4)  # Ray kills idle workers above its soft limit after 1 s idle
print(json.dumps([ran, [p for p in ran if psutil.pid_exists(p)]]))
"""


def test_a_local_ray_cluster_keeps_a_worker_per_concurrent_task(tmp_path):
    """With two tasks per CPU, the (up to) four workers that ran four tasks at once are all
    still there after a pause, idle, for the next tasks (Ray's default soft limit, one idle
    worker per CPU, kills the others after a second; a new one spends 1.7-1.9 CPU s on its
    imports)."""
    env = dict(os.environ, RAY_worker_niceness="0")
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    r = subprocess.run([sys.executable, "-c", KEEPS_WORKERS, str(barrier)], capture_output=True,
                       text=True, timeout=300, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    ran, alive = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(ran) == 4 and alive == ran, (ran, alive)


def fleet_command(how: str) -> list:
    """The fleet CLI as the docs give it: ``python -m springride.fleet`` (the module's own
    docstring) or the ``springride-fleet`` console script of the venv."""
    if how == "module":
        return [sys.executable, "-m", "springride.fleet"]
    script = os.path.join(os.path.dirname(sys.executable), "springride-fleet")
    assert os.path.exists(script), script
    return [script]


@pytest.mark.parametrize("how", ["module", "console_script"])
def test_fleet_cli_on_s3_both_ways(moto_server, cli_reference, how):
    """Both invocations on an s3:// input (an earlier round: as `__main__`, Ray pickled the map
    function by value with the module's boto3 client cache, "cannot pickle 'SSLContext'"), in
    their own process; the progress goes to stderr as plain lines (not a terminal)."""
    s3 = boto3.client("s3", endpoint_url=moto_server)
    bucket = f"both-{how.replace('_', '-')}"
    s3.create_bucket(Bucket=bucket)
    keys = list(fleet_layout())[:2]
    for key in keys:
        s3.upload_file(str(fleet_layout()[key]), bucket, key)
    env = dict(os.environ, RAY_worker_niceness="0")
    r = subprocess.run([*fleet_command(how), f"s3://{bucket}/raw", f"s3://{bucket}/results",
                        "--endpoint-url", moto_server, "--engine", "ray", "--num-cpus", "1",
                        "--json", *FLAGS],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["analysed"] == 2 and not summary["failed"], summary
    assert summary["progress"]["files_done"] == summary["progress"]["files_total"] == 2
    assert "\r" not in r.stderr
    assert "progress: 2/2 files" in r.stderr, r.stderr[-2000:]
    tables, _ = read_outputs_s3(s3, bucket, "results/")
    assert len(tables) == 2
    for t in tables.values():
        rel = t.column("input")[0].as_py().split("/", 3)[3]
        assert_table_matches_cli(t.drop_columns(EXTRA), cli_reference[rel])


def imported_top_modules(path):
    """Top-level modules a file imports, split into (module level, inside `run_dask`)."""
    import ast

    tree = ast.parse(open(path).read())
    dask_fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "run_dask")
    inside = {id(n) for n in ast.walk(dask_fn)}
    top, dask = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names = [node.module]
        else:
            continue
        for n in names:
            (dask if id(node) in inside else top).add(n.split(".")[0])
    return top, dask


def test_the_fleet_extra_declares_every_import_of_the_fleet_module():
    """Every third-party module `springride/fleet.py` imports is declared: in the package's
    dependencies or its `fleet` extra (the `dask` extra for `run_dask`), `tomli` only where
    it is imported (Python < 3.11)."""
    import tomllib

    from packaging.requirements import Requirement

    from conftest import ROOT

    meta = tomllib.loads((ROOT / "python/pyproject.toml").read_text())["project"]
    extras = meta["optional-dependencies"]
    reqs = lambda lst: {Requirement(r).name.lower(): Requirement(r) for r in lst}
    base, fleet_x, dask_x = reqs(meta["dependencies"]), reqs(extras["fleet"]), reqs(extras["dask"])
    assert "springride" in dask_x and "fleet" in dask_x["springride"].extras
    # an import name -> the distribution that provides it
    dist = {"botocore": "boto3", "tomli": "tomli"}
    top, in_dask = imported_top_modules(ROOT / "python/springride/fleet.py")
    third = lambda mods: {dist.get(m, m) for m in mods - set(sys.stdlib_module_names) - {"springride", "tomllib"}}
    missing = third(top) - set(base) - set(fleet_x)
    assert not missing, f"imported by fleet.py, not declared in its `fleet` extra: {missing}"
    missing = third(in_dask) - set(base) - set(fleet_x) - set(dask_x)
    assert not missing, f"imported by run_dask, not declared in the `dask` extra: {missing}"
    assert "ray" in fleet_x and "data" in fleet_x["ray"].extras
    marker = fleet_x["tomli"].marker
    assert marker is not None and marker.evaluate({"python_version": "3.10"})
    assert not marker.evaluate({"python_version": "3.11"})
    # nothing declared that is not imported (a stale entry drifts too)
    assert set(fleet_x) <= third(top), set(fleet_x) - third(top)


class FakeStream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_progress_rewrites_a_line_on_a_terminal_and_writes_plain_lines_elsewhere():
    now = [0.0]
    for tty in (True, False):
        now[0] = 0.0
        out = FakeStream(tty)
        p = fleet.Progress(3, out, every_s=10.0, tty_every_s=0.2, clock=lambda: now[0])
        now[0] = 1.0
        p.done({"ok": True, "recorded_s": 600.0})
        now[0] = 1.1  # within both intervals: not shown
        p.done({"ok": False, "recorded_s": 0.0})
        now[0] = 2.0
        p.done({"ok": True, "recorded_s": 600.0})  # the last: always shown
        f = p.fields()
        assert (f["files_done"], f["files_total"], f["errors"]) == (3, 3, 1)
        assert f["files_per_s"] == pytest.approx(1.5) and f["realtime_factor"] == pytest.approx(600)
        text = out.getvalue()
        if tty:
            assert text.count("\r") == 2 and text.endswith("3/3 files, 1.50 files/s, 600x real time, 1 errors\n")
        else:
            assert "\r" not in text and text.splitlines() == [
                "progress: 1/3 files, 1.00 files/s, 600x real time, 0 errors",
                "progress: 3/3 files, 1.50 files/s, 600x real time, 1 errors",
            ]


def test_auto_chooses_by_the_job():
    """`--engine auto`: serially for one file (or none), threads in this process for more on
    this machine (as many as Ray would run at once: 2 per CPU for an object store), Ray when a
    cluster is given, by flag or by RAY_ADDRESS."""
    env = os.environ.pop("RAY_ADDRESS", None)
    try:
        assert fleet.choose_engine(0, 8)[0] == "serial"
        engine, why = fleet.choose_engine(1, 8)
        assert engine == "serial" and "1 file" in why
        engine, why = fleet.choose_engine(24, 2)
        assert engine == "threads" and "2 threads" in why and "start" in why
        engine, why = fleet.choose_engine(64, 2, cpus_per_task=0.5)
        assert engine == "threads" and "4 threads" in why  # two per CPU for s3://
        assert "3 threads" in fleet.choose_engine(3, 8)[1]  # never more threads than files
        engine, why = fleet.choose_engine(1, 2, ray_address="ray://head:10001")
        assert engine == "ray" and "ray://head:10001" in why
        os.environ["RAY_ADDRESS"] = "auto"
        assert fleet.choose_engine(2, 2) == ("ray", "a Ray cluster is given (auto)")
    finally:
        os.environ.pop("RAY_ADDRESS", None)
        if env is not None:
            os.environ["RAY_ADDRESS"] = env


def test_the_cli_says_which_engine_auto_chose(tmp_path, capsys):
    src = tmp_path / "in"
    for key, f in list(fleet_layout().items())[:2]:
        copy_as(f, src / key)
    assert fleet.main([str(src), str(tmp_path / "out"), "--num-cpus", "2", "--json",
                       *FLAGS]) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out.strip().splitlines()[-1])
    assert summary["engine"] == "threads" and summary["engine_asked"] == "auto"
    assert summary["threads"] == 2 and summary["startup_s"] == 0.0
    assert "engine: threads (2 files on this machine's 2 CPUs: 2 threads" in cap.err
    # one file left to do (the other's output removed): serially
    done = sorted((tmp_path / "out").rglob("*.parquet"))
    done[0].unlink()
    assert fleet.main([str(src), str(tmp_path / "out"), "--json", *FLAGS]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out.strip().splitlines()[-1])["engine"] == "serial"
    assert "engine: serial (1 file to analyse" in cap.err


@pytest.mark.parametrize("scheme", ["file", "s3"])
def test_every_engine_writes_the_same_files(tmp_path, moto_server, scheme):
    """serial, threads, Ray and Dask on the same inputs: the same output files, name for name,
    and the same tables, value for value (the CLI comparison is the tests above); a local
    file is read by path, an object streamed."""
    layout = dict(list(fleet_layout().items())[:4])
    s3 = boto3.client("s3", endpoint_url=moto_server)
    if scheme == "file":
        src = tmp_path / "in"
        for key, f in layout.items():
            copy_as(f, src / key)
        inp, endpoint = str(src), None
    else:
        s3.create_bucket(Bucket="engines")
        for key, f in layout.items():
            s3.upload_file(str(f), "engines", key)
        inp, endpoint = "s3://engines/raw", moto_server
    runners = {
        "serial": fleet.run_serial,
        "threads": lambda tasks: fleet.run_threads(tasks, 3),
        "ray": lambda tasks: fleet.run_ray(tasks, 2, cpus_per_task=0.5),
        "dask": fleet.run_dask,
    }
    got = {}
    for engine, run in runners.items():
        out = str(tmp_path / f"out-{engine}") if scheme == "file" else f"s3://engines/out-{engine}"
        pl = fleet.plan(inp, out, endpoint, analysis_args=FLAGS)
        results = run(pl.tasks)
        assert [r["input"] for r in results] == [t["key"] for t in pl.tasks]  # task order
        assert all(r["ok"] for r in results), results
        assert all(0 < r["cpu_seconds"] <= r["seconds"] * 1.05 + 0.01 for r in results)
        got[engine] = {PurePosixPath(r["output"]).name: (r["output"], r["rows"], r["samples"])
                       for r in results}
    names = set(got["serial"])
    assert len(names) == 4 and all(set(g) == names for g in got.values())

    def read(key):
        if scheme == "file":
            return pq.read_table(key)
        return pq.read_table(io.BytesIO(s3.get_object(Bucket="engines", Key=key)["Body"].read()))

    for name in names:
        ref = read(got["serial"][name][0])
        for engine, g in got.items():
            assert g[name][1:] == got["serial"][name][1:]
            t = read(g[name][0])
            assert t.schema.equals(ref.schema, check_metadata=True), engine
            assert t.equals(ref), (engine, name)
