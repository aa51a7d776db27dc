"""Top-level modules of every crate under REPO_ROOT and the `crate::` references between them
(test modules left out). Prints each crate's module and edge count and every cycle; exit 1 if any.

usage: python3 .ci/module-cycles.py [REPO_ROOT]   (default: the repository this file is in)

.ci/test runs it (ARCHITECTURE.md: 0 cycles). The project's shared tool, kept here so the check
needs nothing outside the repository."""
import os, re, sys

root = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
crates = []
for d, _, files in os.walk(root):
    # vendor/: third-party crates kept as published (vendor/*/SPRINGRIDE.md), not ours to check
    if "/target" in d or "/.git" in d or "/node_modules" in d or "/vendor" in d:
        continue
    if "Cargo.toml" in files and os.path.isdir(os.path.join(d, "src")):
        crates.append(os.path.join(d, "src"))

USE = re.compile(r"\bcrate::(\{[^;]*?\}|[A-Za-z_][A-Za-z0-9_]*)", re.S)
TEST = re.compile(r"#\[cfg\(test\)\]\s*(pub\s+)?mod\s+\w+\s*\{", re.S)

def strip_tests(text):
    m = TEST.search(text)
    return text[: m.start()] if m else text

def top_names(group):
    if not group.startswith("{"):
        return {group}
    names, depth, cur = set(), 0, ""
    for ch in group[1:-1]:
        if ch == "{": depth += 1
        elif ch == "}": depth -= 1
        elif ch == "," and depth == 0:
            names.add(cur.strip().split("::")[0]); cur = ""; continue
        cur += ch
    if cur.strip():
        names.add(cur.strip().split("::")[0])
    return {n for n in names if n and n != "self"}

bad = 0
for src in sorted(crates):
    mods = {}
    for d, _, files in os.walk(src):
        for f in files:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(d, f), src)
            top = rel.split(os.sep)[0]
            top = top[:-3] if top.endswith(".rs") else top
            if top in ("main", "lib", "bin"):
                continue
            text = strip_tests(open(os.path.join(d, f), encoding="utf-8", errors="replace").read())
            text = re.sub(r"//[^\n]*", "", text)
            for m in USE.finditer(text):
                for n in top_names(m.group(1)):
                    if n != top:
                        mods.setdefault(top, set()).add(n)
            mods.setdefault(top, set())
    # strongly connected components (Tarjan)
    index, low, stack, on, sccs, i = {}, {}, [], set(), [], [0]
    def visit(v):
        index[v] = low[v] = i[0]; i[0] += 1; stack.append(v); on.add(v)
        for w in mods.get(v, ()):
            if w not in mods: continue
            if w not in index:
                visit(w); low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop(); on.discard(w); comp.append(w)
                if w == v: break
            if len(comp) > 1: sccs.append(sorted(comp))
    sys.setrecursionlimit(10000)
    for v in list(mods):
        if v not in index: visit(v)
    name = os.path.relpath(os.path.dirname(src), root) or "."
    for c in sccs:
        print(f"{name}: cycle among {', '.join(c)}")
    bad += len(sccs)
    print(f"{name}: {len(mods)} top-level modules, {sum(len(v & set(mods)) for v in mods.values())} edges, {len(sccs)} cycles")
sys.exit(1 if bad else 0)
