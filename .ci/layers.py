"""Checks the layer rule of ARCHITECTURE.md: every `crate::<module>` reference (outside test
modules and comments) of a top-level module of src/ points to an allowed module.

usage: python3 .ci/layers.py   (from the repository root; exit 1 on a violation)"""
import os, re, sys

CORE = {"damage_edit", "envelope", "fatigue", "geo", "iso2631", "lanes", "named", "network", "qa", "quarter_car", "rainflow",
        "road", "route", "spectra", "stats", "strain_life", "sweep", "welch", "Named", "Sample"}
BOTTOM = {"proto", "event", "clock", "field_error"}
ALLOWED = {
    "proto": set(), "event": {"proto"}, "clock": set(), "field_error": set(),
    "codec": {"event"},
    "model_file": CORE,
    "export": {"event"},
    "recording": BOTTOM,
    "sources": BOTTOM | {"codec", "recording"} | CORE,
    "evaluate": BOTTOM | CORE,
    "live": BOTTOM | {"recording"} | CORE,
    "upload": BOTTOM,
    "config": BOTTOM | {"codec", "model_file", "export", "recording", "sources", "evaluate", "live", "upload"} | CORE,
    "app": BOTTOM | {"codec", "model_file", "export", "recording", "sources", "evaluate", "live", "upload", "config"} | CORE,
    "commands": None,  # anything
}
USE = re.compile(r"\bcrate::(\{[^;]*?\}|[A-Za-z_][A-Za-z0-9_]*)", re.S)
TEST = re.compile(r"#\[cfg\(test\)\]\s*(pub\s+)?mod\s+\w+\s*\{", re.S)

def names(group):
    if not group.startswith("{"):
        return {group}
    out, depth, cur = set(), 0, ""
    for ch in group[1:-1]:
        if ch == "{": depth += 1
        elif ch == "}": depth -= 1
        elif ch == "," and depth == 0:
            out.add(cur.strip().split("::")[0]); cur = ""; continue
        cur += ch
    out.add(cur.strip().split("::")[0])
    return {n for n in out if n and n != "self"}

bad = 0
for d, _, files in os.walk("src"):
    for f in files:
        if not f.endswith(".rs"):
            continue
        path = os.path.join(d, f)
        top = os.path.relpath(path, "src").split(os.sep)[0].removesuffix(".rs")
        if top in ("lib", "main"):
            continue
        if top not in ALLOWED:
            print(f"{path}: top-level module `{top}` has no layer in .ci/layers.py"); bad += 1
            continue
        text = open(path, encoding="utf-8").read()
        m = TEST.search(text)
        text = re.sub(r"//[^\n]*", "", text[: m.start()] if m else text)
        allowed = ALLOWED[top]
        for u in USE.finditer(text):
            for n in names(u.group(1)):
                if n != top and allowed is not None and n not in allowed:
                    print(f"{path}: `{top}` may not import `crate::{n}`"); bad += 1
print(f"layers: {bad} violation(s)")
sys.exit(1 if bad else 0)
