"""Fleet pipeline throughput on this machine: N one-hour recordings in a loopback S3 store
(moto), the pipeline serially in one process (one core) and on Ray local with all CPUs.

    python -P python/bench_fleet.py HOUR.mcap [HOUR2.mcap ...] [--copies 64] [--serial-files 16]

Prints files/s, recorded hours per wall second and the real-time factor per core, including
the reads from the store (the moto server runs in this process and takes CPU too). Not a test:
the coordinator runs it once (timings depend on the machine's load).
"""

import argparse
import json
import os
import time

import boto3

from springride import fleet


def main():
    p = argparse.ArgumentParser()
    p.add_argument("hours", nargs="+")
    p.add_argument("--copies", type=int, default=64)
    p.add_argument("--serial-files", type=int, default=16)
    p.add_argument("--cpus", type=int, default=os.cpu_count())
    a = p.parse_args()
    from moto.server import ThreadedMotoServer

    for k, v in {"AWS_ACCESS_KEY_ID": "x", "AWS_SECRET_ACCESS_KEY": "x",
                 "AWS_DEFAULT_REGION": "us-east-1"}.items():
        os.environ[k] = v
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    url = f"http://{host}:{port}"
    s3 = boto3.client("s3", endpoint_url=url)
    s3.create_bucket(Bucket="bench")
    t0 = time.perf_counter()
    datas = [open(h, "rb").read() for h in a.hours]
    for i in range(a.copies):
        s3.put_object(Bucket="bench", Key=f"raw/car-{i % 8}/hour-{i:03d}.mcap",
                      Body=datas[i % len(datas)])
    print(f"uploaded {a.copies} files ({sum(len(d) for d in datas) / len(datas) / 1e6:.0f} MB "
          f"each) in {time.perf_counter() - t0:.1f} s", flush=True)
    flags = ["--segment", "60"]
    out = {}
    # one core: the same task function, one file after the other, in this process
    pl = fleet.plan("s3://bench/raw", "s3://bench/serial", url, analysis_args=flags)
    tasks = pl.tasks[: a.serial_files]
    t0 = time.perf_counter()
    res = fleet.run_serial(tasks)
    wall = time.perf_counter() - t0
    assert all(r["ok"] for r in res), res
    rec = sum(r["recorded_s"] for r in res)
    out["serial"] = {"files": len(res), "wall_s": wall, "files_per_s": len(res) / wall,
                     "realtime_factor": rec / wall, "realtime_per_core": rec / wall}
    print(json.dumps(out["serial"]), flush=True)
    # Ray local on all CPUs (started before timing: `ray.init` takes seconds)
    import ray

    ray.init(num_cpus=a.cpus, include_dashboard=False, log_to_driver=False)
    fleet.run_ray([])
    pl = fleet.plan("s3://bench/raw", "s3://bench/ray", url, analysis_args=flags)
    t0 = time.perf_counter()
    res = fleet.run_ray(pl.tasks)
    wall = time.perf_counter() - t0
    assert all(r["ok"] for r in res), [r for r in res if not r["ok"]][:2]
    rec = sum(r["recorded_s"] for r in res)
    out["ray"] = {"files": len(res), "cpus": a.cpus, "wall_s": wall,
                  "files_per_s": len(res) / wall, "realtime_factor": rec / wall,
                  "realtime_per_core": rec / wall / a.cpus,
                  "speedup_vs_one_core": (len(res) / wall) / out["serial"]["files_per_s"],
                  "task_seconds_mean": sum(r["seconds"] for r in res) / len(res)}
    print(json.dumps(out["ray"]), flush=True)
    print(f"load average at the end: {os.getloadavg()}")
    server.stop()


if __name__ == "__main__":
    main()
