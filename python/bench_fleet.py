"""Fleet pipeline throughput on this machine: N one-hour recordings in a loopback S3 store
(moto, its own process), the Ray pipeline on Ray local with 1 and with 2 CPUs.

    python -P python/bench_fleet.py HOUR.mcap [HOUR2.mcap ...] [--copies 64] [--cpus 1,2]

Runs the Ray pipeline on Ray local with 1 CPU, then with 2, and prints files/s, the real-time
factor and the real-time factor per core, reads from the store included (the moto server runs
in its own process on the same cores). Not a test: timings depend on the machine's load.
"""

import argparse
import json
import os
import subprocess
import sys
import time

import boto3

from springride import fleet


def main():
    p = argparse.ArgumentParser()
    p.add_argument("hours", nargs="+")
    p.add_argument("--copies", type=int, default=64)
    p.add_argument("--cpus", default="1,2", help="Ray local CPU counts to run, in order")
    a = p.parse_args()
    for k, v in {"AWS_ACCESS_KEY_ID": "x", "AWS_SECRET_ACCESS_KEY": "x",
                 "AWS_DEFAULT_REGION": "us-east-1"}.items():
        os.environ[k] = v
    # The S3 server in its own process (so its GIL is not the driver's); it shares the
    # machine's cores with the workers, as the reads are part of what is measured.
    port = free_port()
    server = subprocess.Popen([sys.executable, "-m", "moto.server", "-H", "127.0.0.1",
                               "-p", str(port)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    s3 = boto3.client("s3", endpoint_url=url)
    for _ in range(100):
        try:
            s3.list_buckets()
            break
        except Exception:
            time.sleep(0.2)
    try:
        s3.create_bucket(Bucket="bench")
        t0 = time.perf_counter()
        datas = [open(h, "rb").read() for h in a.hours]
        for i in range(a.copies):
            s3.put_object(Bucket="bench", Key=f"raw/car-{i % 8}/hour-{i:03d}.mcap",
                          Body=datas[i % len(datas)])
        print(f"uploaded {a.copies} files ({sum(len(d) for d in datas) / len(datas) / 1e6:.0f} "
              f"MB each) in {time.perf_counter() - t0:.1f} s", flush=True)
        flags = ["--segment", "60"]
        import ray

        runs = {}
        for cpus in [int(c) for c in a.cpus.split(",")]:
            # started before timing: `ray.init` takes seconds
            ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
            fleet.run_ray([])
            pl = fleet.plan("s3://bench/raw", f"s3://bench/ray{cpus}", url, analysis_args=flags)
            t0 = time.perf_counter()
            res = fleet.run_ray(pl.tasks)
            wall = time.perf_counter() - t0
            ray.shutdown()
            assert all(r["ok"] for r in res), [r for r in res if not r["ok"]][:2]
            rec = sum(r["recorded_s"] for r in res)
            runs[cpus] = {"files": len(res), "cpus": cpus, "wall_s": wall,
                          "files_per_s": len(res) / wall, "realtime_factor": rec / wall,
                          "realtime_per_core": rec / wall / cpus,
                          "task_seconds_mean": sum(r["seconds"] for r in res) / len(res),
                          "load_avg_after": os.getloadavg()}
            if 1 in runs and cpus != 1:
                runs[cpus]["speedup_vs_1_cpu"] = (runs[cpus]["files_per_s"]
                                                  / runs[1]["files_per_s"])
            print(json.dumps(runs[cpus]), flush=True)
    finally:
        server.terminate()
        server.wait()


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


if __name__ == "__main__":
    main()
