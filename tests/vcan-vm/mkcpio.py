#!/usr/bin/env python3
"""Write an uncompressed newc cpio archive (Linux initramfs) of a staging directory.

Usage: mkcpio.py STAGING_DIR OUT.cpio
Adds /dev/console (char 5:1) itself, so no root (mknod) is needed on the host.
Owner is root:root for every entry.
"""
import os
import stat
import sys


def main():
    src, out_path = sys.argv[1], sys.argv[2]
    ino = [100]

    with open(out_path, "wb") as out:
        def entry(name, mode, data=b"", rmaj=0, rmin=0, nlink=1):
            ino[0] += 1
            nb = name.encode() + b"\0"
            fields = [ino[0], mode, 0, 0, nlink, 0, len(data), 0, 0, rmaj, rmin, len(nb), 0]
            hdr = b"070701" + b"".join(b"%08X" % f for f in fields)
            out.write(hdr + nb)
            out.write(b"\0" * ((4 - (len(hdr) + len(nb)) % 4) % 4))
            out.write(data)
            out.write(b"\0" * ((4 - len(data) % 4) % 4))

        entry("dev", stat.S_IFDIR | 0o755, nlink=2)
        entry("dev/console", stat.S_IFCHR | 0o600, rmaj=5, rmin=1)
        for root, dirs, files in os.walk(src):
            dirs.sort()
            rel_root = os.path.relpath(root, src)
            for d in dirs:
                rel = os.path.normpath(os.path.join(rel_root, d))
                if rel == "dev":
                    continue
                p = os.path.join(root, d)
                if os.path.islink(p):
                    entry(rel, stat.S_IFLNK | 0o777, os.readlink(p).encode())
                else:
                    entry(rel, stat.S_IFDIR | 0o755, nlink=2)
            for f in sorted(files):
                p = os.path.join(root, f)
                rel = os.path.normpath(os.path.join(rel_root, f))
                if os.path.islink(p):
                    entry(rel, stat.S_IFLNK | 0o777, os.readlink(p).encode())
                else:
                    mode = os.stat(p).st_mode
                    with open(p, "rb") as fh:
                        entry(rel, stat.S_IFREG | (mode & 0o7777), fh.read())
        entry("TRAILER!!!", 0)


if __name__ == "__main__":
    main()
