"""springride: per-segment quarter-car sweep, fatigue life and ISO 2631-1 ride comfort of
suspension test-drive recordings, from Python.

``analyze`` runs the same Rust chain as ``springride analyze`` (the GIL is released while it
runs) and returns its results as a ``pyarrow.Table``: one row per segment × stiffness variant,
columns named as the JSON fields of ``springride analyze --format json``, flattened
(``input.rms_mps2`` → ``input_rms_mps2``; a variant's fields keep their names; a nested
object such as ``stress_range_histogram`` gives ``stress_range_histogram_counts`` etc.). Every
value is bit for bit the CLI's.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import PurePath
from typing import Any, Iterable, Mapping, Optional, Union

import pyarrow as pa

from ._native import SpringrideError, __version__
from . import _native

__all__ = [
    "analyze",
    "inspect",
    "settings",
    "design_id",
    "recording_metadata",
    "overrides_from_args",
    "overrides_to_args",
    "SpringrideError",
    "__version__",
]

Source = Union[str, os.PathLike, bytes, bytearray, memoryview, Any]
Config = Union[None, str, os.PathLike, Mapping[str, Any]]


def overrides_to_args(overrides: Mapping[str, Any]) -> list[str]:
    """The CLI arguments for keyword overrides named as the CLI's flags (to run
    ``springride analyze`` with the settings of a Python call; the calls themselves pass the
    keywords to the native module as they are, checked there).

    ``stiffness_n_per_mm=[14, 20, 32]`` → ``--stiffness-n-per-mm 14,20,32``;
    ``segment="whole"`` → ``--segment whole``; ``preload=False`` → ``--no-preload``;
    ``no_preload=True`` → ``--no-preload``. ``None`` values are left out.
    """
    args: list[str] = []
    for key, value in overrides.items():
        if value is None:
            continue
        flag = "--" + key.replace("_", "-")
        if isinstance(value, bool):
            if key in ("preload", "no_preload"):
                on = value if key == "preload" else not value
                args.append("--preload" if on else "--no-preload")
            elif value:
                args.append(flag)
            continue
        if isinstance(value, (list, tuple)):
            value = ",".join(_num(v) for v in value)
        elif isinstance(value, (int, float)):
            value = _num(value)
        elif isinstance(value, os.PathLike):
            value = os.fspath(value)
        args.extend([flag, str(value)])
    return args


def overrides_from_args(args: Iterable[str]) -> dict[str, Any]:
    """The keyword overrides of ``springride analyze``'s analysis flags, the inverse of
    :func:`overrides_to_args`: ``["--segment", "whole", "--no-preload"]`` →
    ``{"segment": "whole", "no_preload": True}``. Values stay text, read by the native module
    as the CLI reads them; a later flag wins, as on the command line."""
    flags = {flag.split()[0]: (key, flag, switch) for key, flag, switch in _native.override_keys()}
    out: dict[str, Any] = {}
    it = iter(args)
    for arg in it:
        name, eq, value = str(arg).partition("=")
        if name not in flags:
            raise SpringrideError(
                f"unexpected argument '{arg}' found; the analysis flags are "
                + ", ".join(flags))
        key, flag, switch = flags[name]
        if switch and eq:
            raise SpringrideError(
                f"unexpected value '{value}' for '{flag}' found; no more were expected")
        if not switch and not eq:
            value = next(it, None)
            if value is None:
                raise SpringrideError(f"a value is required for '{flag}' but none was supplied")
        out.pop(key, None)  # re-inserted last: the later of --preload/--no-preload wins
        out[key] = True if switch else value
    return out


def _num(v: Any) -> str:
    # repr of a float is its shortest round-trip form: Rust parses back the same double.
    return repr(float(v)) if isinstance(v, float) else str(v)


def _config_args(config: Config) -> tuple[Optional[str], Optional[str]]:
    if config is None:
        return None, None
    if isinstance(config, Mapping):
        return None, json.dumps(dict(config), allow_nan=False)
    return os.fspath(config), None


def _label_of(source: Any) -> Optional[str]:
    name = getattr(source, "name", None)
    if isinstance(name, (str, os.PathLike)) and not isinstance(source, (str, os.PathLike)):
        return PurePath(os.fspath(name)).stem or None
    return None


def analyze(
    source: Source,
    config: Config = None,
    *,
    label: Optional[str] = None,
    segments: Union[None, str, os.PathLike] = None,
    **overrides: Any,
) -> pa.Table:
    """Analyse one recording as ``springride analyze SOURCE`` does.

    ``source``: a path (MCAP, CSV or candump log, by extension), ``bytes``, or a binary
    file-like object (read once, front to back, in ``read(n)`` calls: an object-store stream
    needs no temporary file); bytes and streams are MCAP. ``config``: a TOML file (its
    ``[analysis]`` table) or a dict with the keys of ``[analysis]``. ``overrides``: the CLI's
    analysis flags by name (``stiffness_n_per_mm=[14, 20, 32]`` or ``"14:32:2"``,
    ``segment="whole"`` or ``10``, ``damping_ns_per_m=1556.4``, ``residue="repeat"``,
    ``preload=False``, ``strict=True``, ...; ``None`` is not given), checked as the CLI checks
    its flags and with its messages (an unknown keyword is an error naming the valid ones). ``label``: the road label of the input's segments
    (default: the file stem, as the CLI; ``"input"`` for bytes). ``segments``: a segments CSV.

    Returns the long table (see the module doc); its schema metadata carries
    ``springride_version``, ``label``, ``sample_rate_hz`` and the recording's ``springride``
    metadata record as JSON.
    """
    config_path, analysis_json = _config_args(config)
    if label is None:
        label = _label_of(source)
    if isinstance(source, (bytearray, memoryview)):
        source = bytes(source)
    ipc, used_label, fs, metadata = _native.analyze(
        source,
        config_path,
        analysis_json,
        overrides,
        label,
        None if segments is None else os.fspath(segments),
    )
    table = pa.ipc.open_stream(ipc).read_all()
    record = next((m for name, m in metadata if name == "springride"), {})
    return table.replace_schema_metadata(
        {
            "springride_version": __version__,
            "label": used_label,
            "sample_rate_hz": repr(fs),
            "recording_metadata": json.dumps(record, sort_keys=True),
        }
    )


def recording_metadata(table: pa.Table) -> dict:
    """The ``springride`` metadata record of the recording an :func:`analyze` table came from:
    string keys and values such as ``vehicle`` and ``software_version`` (``springride synth``
    adds ``road``, ``seed``, ``sample_rate_hz``, ``command``), read from the table's schema
    metadata; ``{}`` when the recording had none (a CSV or candump input, or a table not made
    by :func:`analyze`)."""
    md = table.schema.metadata or {}
    return json.loads(md.get(b"recording_metadata", b"{}"))


def settings(config: Config = None, **overrides: Any) -> str:
    """The effective ``[analysis]`` settings (config, then overrides, validated) as TOML."""
    config_path, analysis_json = _config_args(config)
    return _native.settings(config_path, analysis_json, overrides)


def design_id(config: Config = None, **overrides: Any) -> str:
    """A short id of the analysis settings: the first 16 hex digits of the SHA-256 of
    :func:`settings` (the same design gives the same id, whatever spelled it)."""
    return hashlib.sha256(settings(config, **overrides).encode()).hexdigest()[:16]


def inspect(source: Source) -> dict:
    """``springride inspect --json`` of one MCAP recording, as a dict.

    A path is inspected in place; bytes or a file-like object are written to a temporary file
    first (``inspect`` walks the file twice)."""
    if isinstance(source, (str, os.PathLike)):
        return json.loads(_native.inspect(os.fspath(source)))
    import tempfile

    data = bytes(source) if isinstance(source, (bytes, bytearray, memoryview)) else source.read()
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "input.mcap")
        with open(p, "wb") as f:
            f.write(data)
        report = json.loads(_native.inspect(p))
    report["path"] = _label_of(source) or "<bytes>"
    return report
