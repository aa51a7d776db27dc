"""Shared fixtures of the Python package tests (run by .ci/test in the wheel's venv)."""

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "fixtures"


def cli_bin() -> str:
    b = os.environ.get("SPRINGRIDE_BIN") or str(
        ROOT / "target/x86_64-unknown-linux-gnu/release/springride"
    )
    assert Path(b).exists(), f"the springride CLI is not built: {b} (set SPRINGRIDE_BIN)"
    return b


def cli(*args, cwd=None) -> subprocess.CompletedProcess:
    """Run the springride CLI; fail the test on a non-zero exit."""
    env = dict(os.environ, SPRINGRIDE_LOG="error")
    p = subprocess.run([cli_bin(), *map(str, args)], capture_output=True, text=True,
                       cwd=cwd, env=env)
    assert p.returncode == 0, f"springride {' '.join(map(str, args))}: {p.stderr}"
    return p


def cli_json(path, *flags) -> list:
    """`springride analyze PATH --format json FLAGS`: the segment objects."""
    out = cli("analyze", path, "--format", "json", *flags).stdout
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def flatten_reference(segments: list) -> tuple[list, list]:
    """The long table the package promises, built from the CLI's JSON independently of the
    Rust code: (column names in JSON order, rows as dicts). One row per segment × variant; a
    segment without variants gives one row with the variant columns missing (null)."""
    seg_cols, var_cols = [], []

    def cols_of(obj, skip, into):
        for k, v in obj.items():
            if k == skip:
                continue
            if isinstance(v, dict):
                for k2 in v:
                    if f"{k}_{k2}" not in into:
                        into.append(f"{k}_{k2}")
            elif k not in into:
                into.append(k)

    for s in segments:
        cols_of(s, "variants", seg_cols)
        for v in s["variants"]:
            cols_of(v, None, var_cols)
    # a segment field named as a variant field is prefixed `segment_`
    rename = {c: f"segment_{c}" for c in seg_cols if c in var_cols}
    seg_cols = [rename.get(c, c) for c in seg_cols]
    rows = []
    for s in segments:
        base = {}
        for k, v in s.items():
            if k == "variants":
                continue
            if isinstance(v, dict):
                base.update({f"{k}_{k2}": v2 for k2, v2 in v.items()})
            else:
                base[rename.get(k, k)] = v
        for v in s["variants"] or [None]:
            row = dict(base)
            if v is not None:
                for k, x in v.items():
                    if isinstance(x, dict):
                        row.update({f"{k}_{k2}": x2 for k2, x2 in x.items()})
                    else:
                        row[k] = x
            row.update(qa_flat(s))
            rows.append(row)
    names = [c for c in seg_cols + var_cols if c != "qa_replaced_samples"]
    return names + list(qa_flat(segments[0]) if segments else []), rows


# The checks of the `qa` object and the field that is each one's measured value.
QA_VALUES = {"spikes": None, "flat": None, "clipped": None, "dropouts": None,
             "offset": "mean_mps2", "drift": "slope_mps2_per_min", "noise": "rms_mps2"}


def qa_flat(s: dict) -> dict:
    """The typed QA columns of a segment, from its JSON: `qa_<check>_count`, `qa_<check>_value`
    (null where the check has no value), `qa_failed` (the quality flag), `qa_replaced_samples`
    (null in `report` mode); the table puts them last."""
    qa = s["qa"]
    out = {}
    for check, field in QA_VALUES.items():
        out[f"qa_{check}_count"] = qa[check]["count"]
        out[f"qa_{check}_value"] = float(qa[check][field]) if field and qa[check][field] is not None else None
    out["qa_failed"] = "qa_failed" in s["quality"]
    out["qa_replaced_samples"] = s.get("qa_replaced_samples")
    return out


def same_value(a, b) -> bool:
    """Exact equality; floats bit for bit (NaN equal to NaN), lists element-wise; an object
    (the segment's `qa` checks) against the table's JSON text of it, key by key."""
    if isinstance(b, dict):
        if isinstance(a, str):
            a = json.loads(a)
        return isinstance(a, dict) and a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, (float, int)) and not isinstance(b, bool):
        b = float(b)
        return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))
    if isinstance(b, float) and isinstance(a, int) and not isinstance(a, bool):
        return same_value(b, a)
    return a == b and type(a) is type(b)


def assert_table_matches_cli(table, segments):
    """`table` (pyarrow) equals the CLI's JSON segments field by field, exactly."""
    names, rows = flatten_reference(segments)
    # every JSON field is a column, in the JSON's order, and there is no other column
    assert table.column_names == names, (set(names) ^ set(table.column_names))
    assert table.num_rows == len(rows)
    got = table.select(names).to_pylist()
    for i, (g, want) in enumerate(zip(got, rows)):
        for k in names:
            assert same_value(g[k], want.get(k)), (i, k, g[k], want.get(k))


@pytest.fixture(scope="session")
def fixture_files():
    return [FIXTURES / "residential.mcap", FIXTURES / "rural.mcap"]


@pytest.fixture(scope="session")
def moto_server():
    """An S3-compatible server on loopback (moto), with test credentials in the env."""
    from moto.server import ThreadedMotoServer

    for k, v in {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
                 "AWS_DEFAULT_REGION": "us-east-1"}.items():
        os.environ[k] = v
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    yield f"http://{host}:{port}"
    server.stop()


def copy_as(src: Path, dst: Path) -> Path:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    return dst
