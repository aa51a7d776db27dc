"""Type stub of ``springride._native``, the Rust extension behind the ``springride`` package
(python/src/lib.rs). Call it through ``springride.analyze``, ``settings`` and ``inspect``."""

import os
from typing import Any, Mapping, Optional, Union

__version__: str
"""The springride version (the CLI's ``springride --version``)."""

class SpringrideError(Exception):
    """An analysis or input error, with the CLI's message (it names the field, file or byte)."""

def analyze(
    source: Union[str, os.PathLike[str], bytes, Any],
    config_path: Optional[Union[str, os.PathLike[str]]] = None,
    analysis_json: Optional[str] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    label: Optional[str] = None,
    segments: Optional[Union[str, os.PathLike[str]]] = None,
) -> tuple[bytes, str, float, list[tuple[str, dict[str, str]]]]:
    """Analyse one recording (a path, MCAP bytes, or a binary file-like object with
    ``read(n)``) under a TOML file or the ``[analysis]`` keys as JSON, then the keyword
    overrides. Returns the long table as an Arrow IPC stream, the label used, the sample rate
    (Hz) and the MCAP metadata records ``(name, {key: value})`` in file order."""

def settings(
    config_path: Optional[Union[str, os.PathLike[str]]] = None,
    analysis_json: Optional[str] = None,
    overrides: Optional[Mapping[str, Any]] = None,
) -> str:
    """The effective ``[analysis]`` settings (config, then overrides, validated) as TOML."""

def inspect(path: Union[str, os.PathLike[str]]) -> str:
    """``springride inspect --json`` of one MCAP file, as JSON text (one object)."""

def override_keys() -> list[tuple[str, str, bool]]:
    """The keyword overrides in the CLI's order: ``(key, flag as the CLI's errors name it,
    is a switch)``, e.g. ``("segment", "--segment <whole|markers|route|SECONDS|METRESm>", False)``."""
