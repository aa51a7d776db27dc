"""The Python package against the CLI: same numbers bit for bit, whatever the source form."""

import io
import json
import os
import subprocess
import threading

import pyarrow.parquet as pq
import pytest

import springride
from conftest import FIXTURES, assert_table_matches_cli, cli, cli_bin, cli_json, copy_as

SETTINGS = [
    ({}, []),
    ({"segment": "whole"}, ["--segment", "whole"]),
    ({"segment": 10, "stiffness_n_per_mm": [14, 20.5, 32]},
     ["--segment", "10", "--stiffness-n-per-mm", "14,20.5,32"]),
    ({"damping_ns_per_m": 1556.4, "residue": "repeat", "life_target_blocks": 1e5,
      "preload": False},
     ["--damping-ns-per-m", "1556.4", "--residue", "repeat", "--life-target-blocks", "1e5",
      "--no-preload"]),
]


def test_version_is_the_cli_version():
    assert cli("--version").stdout.split() == ["springride", springride.__version__]


@pytest.mark.parametrize("overrides,flags", SETTINGS)
@pytest.mark.parametrize("name", ["residential.mcap", "rural.mcap"])
def test_analyze_equals_cli_json(name, overrides, flags):
    path = FIXTURES / name
    table = springride.analyze(path, **overrides)
    assert_table_matches_cli(table, cli_json(path, *flags))


def test_path_bytes_and_file_like_agree(fixture_files):
    for path in fixture_files:
        by_path = springride.analyze(str(path), segment=10)
        data = path.read_bytes()
        by_bytes = springride.analyze(data, label=path.stem, segment=10)
        with open(path, "rb") as f:  # a real file: label from its name
            by_file = springride.analyze(f, segment=10)
        # a non-seekable stream read in small pieces (as an object-store body is)
        class Trickle(io.RawIOBase):
            def __init__(self, b):
                self.b, self.pos = b, 0
            def readable(self):
                return True
            def read(self, n=-1):
                n = min(n if n >= 0 else len(self.b), 4093)
                out = self.b[self.pos:self.pos + n]
                self.pos += len(out)
                return out
        by_stream = springride.analyze(Trickle(data), label=path.stem, segment=10)
        assert by_path.num_rows > 0
        for t in (by_bytes, by_file, by_stream):
            assert t.equals(by_path), path
            assert t.schema.metadata[b"label"] == path.stem.encode()


def test_recording_metadata_is_returned(fixture_files):
    t = springride.analyze(fixture_files[1], segment="whole")
    md = springride.recording_metadata(t)
    assert md["road"] == "rural" and md["vehicle"] == "synthetic"
    assert t.schema.metadata[b"sample_rate_hz"] == b"1000.0"


def test_config_file_dict_and_overrides_agree(tmp_path, fixture_files):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[analysis]\nsegment = "fixed"\nsegment_s = 20.0\n'
                   'stiffness_n_per_mm = [16.0, 24.0]\ndamping_ns_per_m = 1556.4\n')
    path = fixture_files[0]
    ref = cli_json(path, "--config", cfg)
    by_file = springride.analyze(path, cfg)
    by_dict = springride.analyze(path, {"segment": "fixed", "segment_s": 20,
                                        "stiffness_n_per_mm": [16, 24],
                                        "damping_ns_per_m": 1556.4})
    by_kw = springride.analyze(path, segment=20, stiffness_n_per_mm=[16, 24],
                               damping_ns_per_m=1556.4)
    assert_table_matches_cli(by_file, ref)
    assert by_dict.equals(by_file) and by_kw.equals(by_file)
    assert springride.design_id(cfg) == springride.design_id(
        segment=20, stiffness_n_per_mm=[16, 24], damping_ns_per_m=1556.4)
    assert springride.design_id(cfg) != springride.design_id(segment=20)


def test_the_wheel_has_no_upload_and_says_which_field(tmp_path):
    # The wheel is built without the `upload` feature (no S3 client in it): a config that turns
    # `[upload]` on is refused naming the field; the same table turned off is fine.
    cfg = tmp_path / "c.toml"
    cfg.write_text('[upload]\nbucket = "fleet"\n')
    with pytest.raises(springride.SpringrideError, match=r"upload\.enabled.*no S3 upload"):
        springride.settings(cfg)
    cfg.write_text('[upload]\nenabled = false\nbucket = "fleet"\n')
    assert "segment" in springride.settings(cfg)


def test_csv_path_equals_cli(tmp_path):
    src = FIXTURES / "csv/three_axis.csv"
    table = springride.analyze(src, segment="whole")
    assert_table_matches_cli(table, cli_json(src, "--segment", "whole"))


def test_errors_name_the_problem(tmp_path, fixture_files):
    with pytest.raises(springride.SpringrideError, match="not an MCAP"):
        springride.analyze(b"hello world, not a recording")
    with pytest.raises(springride.SpringrideError, match="stiffness"):
        springride.analyze(fixture_files[0], stiffness_n_per_mm="14:x:2")
    with pytest.raises(springride.SpringrideError, match="unknown field"):
        springride.analyze(fixture_files[0], {"no_such_key": 1})
    data = fixture_files[0].read_bytes()
    # --strict: damage is an error that says where the readable part ends
    with pytest.raises(springride.SpringrideError, match="readable up to byte"):
        springride.analyze(data[: len(data) // 2], strict=True)
    with pytest.raises(springride.SpringrideError, match="readable up to byte"):
        springride.analyze(io.BytesIO(data[: len(data) // 2]), strict=True)


def cli_error(*args) -> str:
    """The message of a failing `springride analyze ARGS` (clap's, without `error: ` and its
    hints)."""
    p = subprocess.run([cli_bin(), "analyze", *map(str, args)], capture_output=True,
                       text=True, env=dict(os.environ, SPRINGRIDE_LOG="error"))
    assert p.returncode != 0
    return p.stderr.removeprefix("error: ").split("\n\n")[0]


@pytest.mark.parametrize("overrides,flags", [
    ({"residue": "nonsense"}, ["--residue", "nonsense"]),
    ({"life_model": 3}, ["--life-model", "3"]),
    ({"stiffness_n_per_mm": [14, "x"]}, ["--stiffness-n-per-mm", "14,x"]),
    ({"damping_ns_per_m": "1000:500:100"}, ["--damping-ns-per-m", "1000:500:100"]),
    ({"mass_kg": "heavy"}, ["--mass-kg", "heavy"]),
    ({"segment": "long"}, ["--segment", "long"]),
    ({"wahl_wire_mm": 12}, ["--wahl-wire-mm", "12"]),
    ({"stress_per_newton_mpa": 2, "wahl_wire_mm": 12, "wahl_coil_mm": 90},
     ["--stress-per-newton-mpa", "2", "--wahl-wire-mm", "12", "--wahl-coil-mm", "90"]),
    ({"force_sample_rate": True}, ["--force-sample-rate"]),
])
def test_a_bad_value_gets_the_cli_message(fixture_files, overrides, flags):
    want = cli_error(fixture_files[0], *flags)
    for call in (lambda: springride.analyze(fixture_files[0], **overrides),
                 lambda: springride.settings(**overrides)):
        with pytest.raises(springride.SpringrideError) as e:
            call()
        assert str(e.value) == want


def test_an_unknown_keyword_names_the_valid_ones(fixture_files):
    with pytest.raises(springride.SpringrideError) as e:
        springride.analyze(fixture_files[0], stifness_n_per_mm=[14, 20])
    msg = str(e.value)
    assert "`stifness_n_per_mm`" in msg and "stiffness_n_per_mm" in msg and "segment" in msg
    with pytest.raises(springride.SpringrideError, match="stifness"):
        springride.design_id(stifness_n_per_mm=[14, 20])


def test_typed_keywords_and_flags_agree():
    """Numbers, lists, text in the CLI's syntax, paths and None: the settings of the same
    flags; the flags read back by overrides_from_args give them too."""
    import pathlib

    kw = dict(stiffness_n_per_mm=(14, 16.5), damping_ns_per_m="1000:2000:500", segment=12.5,
              preload=False, life_model="morrow", mass_kg=None,
              model=None, sample_rate_hz=1000, force_sample_rate=True)
    args = springride.overrides_to_args(kw)
    assert springride.settings(**kw) == springride.settings(
        **springride.overrides_from_args(args))
    assert 'segment_s = 12.5' in springride.settings(**kw)
    later = springride.overrides_from_args(["--no-preload", "--preload", "--no-preload",
                                            "--segment=whole"])
    assert list(later.items()) == [("preload", True), ("no_preload", True), ("segment", "whole")]
    assert "preload = false" in springride.settings(**later)  # the later flag wins
    with pytest.raises(springride.SpringrideError, match="unexpected argument '--nope'"):
        springride.overrides_from_args(["--nope"])
    p = pathlib.Path("no/such/model.json")
    with pytest.raises(springride.SpringrideError, match="no/such/model.json"):
        springride.analyze(FIXTURES / "residential.mcap", model=p)


def test_the_package_is_typed():
    import importlib.resources

    files = importlib.resources.files("springride")
    assert files.joinpath("py.typed").is_file()
    stub = files.joinpath("_native.pyi").read_text()
    for name in ("def analyze(", "def settings(", "def inspect(", "def override_keys(",
                 "class SpringrideError", "__version__"):
        assert name in stub
    assert "recording_metadata" in springride.__all__
    assert all(hasattr(springride, n) for n in springride.__all__)


def test_damaged_input_is_read_past_as_the_cli_does(tmp_path, fixture_files):
    """Without --strict a cut recording is evaluated up to the cut and its last segment is
    flagged, from a path, bytes and a stream alike (the CLI's numbers)."""
    full = tmp_path / "full.mcap"  # a recorder file with many chunks (synth writes one)
    cli("synth", "--road", "rural", "--seconds", "120", "--seed", "3", full)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    ref = cli_json(cut, "--segment", "10")
    assert any("truncated" in s["quality"] for s in ref)
    by_path = springride.analyze(cut, segment=10)
    assert_table_matches_cli(by_path, ref)
    by_bytes = springride.analyze(cut.read_bytes(), label="cut", segment=10)
    assert by_bytes.select(by_path.column_names).equals(by_path)


def test_inspect_equals_cli(fixture_files):
    for path in fixture_files:
        ref = json.loads(cli("inspect", "--json", path).stdout)[0]
        assert springride.inspect(path) == ref
        from_bytes = springride.inspect(path.read_bytes())
        assert {k: v for k, v in from_bytes.items() if k != "path"} == {
            k: v for k, v in ref.items() if k != "path"}


def test_threads_analyze_concurrently_with_the_same_results(fixture_files):
    """The GIL is released while Rust runs: threads can run analyses side by side (and get
    the single-threaded results)."""
    ref = {p: springride.analyze(p, segment=10) for p in fixture_files}
    out = {}
    threads = [threading.Thread(target=lambda p=p: out.__setitem__(p, springride.analyze(p, segment=10)))
               for p in fixture_files]
    [t.start() for t in threads]
    [t.join() for t in threads]
    assert all(out[p].equals(ref[p]) for p in fixture_files)


def test_cli_parquet_is_the_same_table(tmp_path, fixture_files):
    import duckdb
    import polars as pl

    path = copy_as(fixture_files[0], tmp_path / "in" / "residential.mcap")
    out = tmp_path / "out"
    cli("analyze", path, "--segment", "10", "--format", "parquet", "--out", out)
    t = pq.read_table(out / "results.parquet")
    py = springride.analyze(path, segment=10)
    assert t.equals(py.replace_schema_metadata(None)), (t.schema, py.schema)
    assert_table_matches_cli(t, cli_json(path, "--segment", "10"))
    # readable by DuckDB and Polars, same numbers
    con = duckdb.connect()
    rows = con.execute(
        f"SELECT segment, stiffness_n_per_mm, aw_mps2, blocks_to_failure FROM "
        f"read_parquet('{out / 'results.parquet'}') ORDER BY segment, stiffness_n_per_mm"
    ).fetchall()
    ref = sorted(zip(*(py.column(c).to_pylist() for c in
                       ("segment", "stiffness_n_per_mm", "aw_mps2", "blocks_to_failure"))))
    assert rows == ref
    df = pl.read_parquet(out / "results.parquet")
    assert df.height == py.num_rows and df["damage"].to_list() == py.column("damage").to_pylist()
    with pytest.raises(AssertionError):  # parquet needs --out
        cli("analyze", path, "--format", "parquet")
