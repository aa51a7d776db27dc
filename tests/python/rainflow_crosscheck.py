"""The `rainflow` package's (PyPI, ASTM E1049-85 §5.4.4) cycles of a signal, as from–to pairs,
for tests/models/spectra.rs: `python3 rainflow_crosscheck.py SIGNAL.json` prints
{"rainflow": version, "cycles": [[from, to, count], …]}, from/to the signal's values at the
cycle's start and end indices (`extract_cycles`)."""

import importlib.metadata
import json
import sys

import rainflow

x = json.load(open(sys.argv[1]))
cycles = [[x[i], x[j], n] for (_r, _m, n, i, j) in rainflow.extract_cycles(x)]
print(json.dumps({"rainflow": importlib.metadata.version("rainflow"), "cycles": cycles}))
