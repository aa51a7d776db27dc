#!/usr/bin/env python3
"""Put kernel modules and their dependencies, in load order, into an initramfs staging folder.

Usage: kmods.py MODULES_ROOT OUT_DIR NAME...

Debian's kernel package ships no modules.dep, so the order comes from each module's own
`.modinfo` section: `depends=` (hard) and `softdep=pre:` (e.g. ext4 needs `crc32c`, an alias
of crc32c_generic). A name matches `NAME.ko[.xz|.zst|.gz]` under MODULES_ROOT with `-` and `_`
equivalent; a module in MODULES_ROOT's modules.builtin (when there) needs nothing. Writes OUT_DIR/NAME.ko (decompressed) for every module needed and OUT_DIR/order
(one name a line, dependencies first). A name not found (nor its alias): exit 3, the missing
names on stdout one a line (the caller extracts them from the kernel package and runs again).
"""
import gzip
import lzma
import os
import sys

# Crypto API names a softdep may use, and the module that provides them without CPU features
# (TCG has no guarantee of SSE4.2).
ALIASES = {"crc32c": "crc32c_generic", "crypto_crc32c": "crc32c_generic"}


def norm(name):
    return name.replace("-", "_")


def load(path):
    with open(path, "rb") as f:
        data = f.read()
    if path.endswith(".xz"):
        return lzma.decompress(data)
    if path.endswith(".gz"):
        return gzip.decompress(data)
    if path.endswith(".zst"):
        import subprocess

        return subprocess.run(["zstd", "-qdc", path], check=True, capture_output=True).stdout
    return data


def modinfo(ko, key):
    """Values of `key=` in the module's .modinfo strings (NUL-separated key=value)."""
    out = []
    for field in ko.split(b"\0"):
        if field.startswith(key.encode() + b"="):
            out.append(field[len(key) + 1 :].decode())
    return out


def main():
    root, out_dir, names = sys.argv[1], sys.argv[2], sys.argv[3:]
    files, builtin = {}, set()
    for dirpath, _dirs, fnames in os.walk(root):
        for fn in fnames:
            if fn == "modules.builtin":
                with open(os.path.join(dirpath, fn)) as f:
                    builtin |= {norm(os.path.basename(l.strip()).split(".ko")[0]) for l in f}
            base = fn.split(".ko")[0]
            if ".ko" in fn:
                files.setdefault(norm(base), os.path.join(dirpath, fn))
    order, seen, missing, blobs = [], set(), [], {}

    def visit(name):
        name = norm(name)
        if name in seen or name in builtin:
            return
        seen.add(name)
        path = files.get(name) or files.get(ALIASES.get(name, ""))
        if path is None:
            missing.append(ALIASES.get(name, name))
            return
        ko = load(path)
        deps = [d for v in modinfo(ko, "depends") for d in v.split(",") if d]
        for soft in modinfo(ko, "softdep"):
            words = soft.split()
            if words and words[0] == "pre:":
                deps += words[1:]
        for d in deps:
            visit(d)
        real = norm(os.path.basename(path).split(".ko")[0])
        if real not in blobs:
            blobs[real] = ko
            order.append(real)

    for n in names:
        visit(n)
    if missing:
        print("\n".join(missing))
        sys.exit(3)
    os.makedirs(out_dir, exist_ok=True)
    for name in order:
        with open(os.path.join(out_dir, name + ".ko"), "wb") as f:
            f.write(blobs[name])
    with open(os.path.join(out_dir, "order"), "w") as f:
        f.write("".join(n + "\n" for n in order))


if __name__ == "__main__":
    main()
