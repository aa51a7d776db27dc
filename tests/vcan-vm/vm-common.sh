# Shared by the throw-away QEMU VM harnesses (tests/vcan-vm/run, tests/power-cut/run); sourced.
# Facts behind it: docs of the vcan VM (TCG only on PVM hosts, Debian's kernel from
# `apt-get download`, busybox initramfs, qemu unpacked, not installed).
#
# The caller defines say() and die(), then calls, in order:
#   vm_fetch                       # packages into $VM_CACHE once (kernel, busybox, qemu + libs)
#   vm_stage_modules DIR NAME...   # the modules and their dependencies into DIR, DIR/order
#   vm_qemu_setup tcg|kvm MEM      # VM_QEMU_ARGS: qemu's command line up to -initrd/-append
# and gets $VM_KERNEL, $VM_BUSYBOX, $VM_QEMU. Environment: SPRINGRIDE_VM_CACHE (default
# ~/.cache/springride-vcan-vm), SPRINGRIDE_QEMU (a qemu-system-x86_64 to use instead).

VM_CACHE=${SPRINGRIDE_VM_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/springride-vcan-vm}
VM_DEBS=$VM_CACHE/debs
VM_QROOT=$VM_CACHE/qemu-root
VM_KROOT=$VM_CACHE/kernel
VM_COMMON_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

vm_elapsed() { python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$1" "$(date +%s.%N)"; }

# Download + unpack (cached): the current linux-image-amd64 kernel (only vmlinuz and the CAN
# modules; other modules are extracted on demand by vm_stage_modules), busybox-static,
# qemu-system-x86 and the libraries it lacks here (no recommends). The .debs stay in the cache.
vm_fetch() {
    mkdir -p "$VM_CACHE"
    if [ ! -f "$VM_CACHE/ready" ]; then
        local tf deb
        tf=$(date +%s.%N)
        command -v apt-get >/dev/null || die "apt-get not found: the VM harness needs a Debian/Ubuntu host"
        rm -rf "$VM_DEBS" "$VM_QROOT" "$VM_KROOT"
        mkdir -p "$VM_DEBS" "$VM_QROOT" "$VM_KROOT"
        _vm_resolve() {
            KPKG=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/{print $2; exit}')
            QPKGS=$(apt-get install -s -q --no-install-recommends qemu-system-x86 2>/dev/null | awk '/^Inst /{print $2}')
        }
        # shellcheck disable=SC2086 # word lists
        _vm_download() { (cd "$VM_DEBS" && apt-get download -q $KPKG busybox-static $QPKGS) ; }
        _vm_resolve
        if [ -z "${KPKG:-}" ] || [ -z "${QPKGS:-}" ] || ! _vm_download; then
            say "package lists stale or missing: apt-get update"
            apt-get update -q >/dev/null || die "apt-get update failed (run as root, or run it yourself first)"
            _vm_resolve
            [ -n "${KPKG:-}" ] || die "cannot resolve the kernel package of linux-image-amd64"
            [ -n "${QPKGS:-}" ] || die "cannot resolve qemu-system-x86 (already installed? then its libs are here)"
            _vm_download || die "apt-get download failed"
        fi
        for deb in "$VM_DEBS"/*.deb; do
            case "$(basename "$deb")" in
                linux-image-*)
                    dpkg-deb --fsys-tarfile "$deb" | tar -x -C "$VM_KROOT" --wildcards \
                        './boot/vmlinuz-*' '*/kernel/net/can/*' '*/kernel/drivers/net/can/*' ;;
                *) dpkg -x "$deb" "$VM_QROOT" ;;
            esac
        done
        echo "$KPKG" > "$VM_CACHE/ready"
        say "fetched $(ls "$VM_DEBS" | wc -l) packages ($(du -sh "$VM_DEBS" | cut -f1)) in $(vm_elapsed "$tf") s"
    fi
    VM_KERNEL=$(ls "$VM_KROOT"/boot/vmlinuz-* | head -1)
    VM_QEMU=${SPRINGRIDE_QEMU:-$VM_QROOT/usr/bin/qemu-system-x86_64}
    VM_BUSYBOX=$VM_QROOT/bin/busybox
    [ -x "$VM_BUSYBOX" ] || VM_BUSYBOX=$VM_QROOT/usr/bin/busybox
    [ -f "$VM_KERNEL" ] && [ -x "$VM_QEMU" ] && [ -x "$VM_BUSYBOX" ] || die "cache $VM_CACHE incomplete: delete it and rerun"
}

# vm_stage_modules DIR NAME...: the named kernel modules and everything they depend on,
# decompressed into DIR, their load order in DIR/order (tests/vcan-vm/kmods.py reads the
# modules' .modinfo: the package has no modules.dep). Modules not unpacked yet are extracted
# from the cached kernel .deb (a few seconds per round, once per cache).
vm_stage_modules() {
    local dir=$1 missing deb round
    shift
    deb=$(ls "$VM_DEBS"/linux-image-*.deb 2>/dev/null | head -1)
    for round in 1 2 3 4 5; do
        if missing=$(python3 "$VM_COMMON_DIR/kmods.py" "$VM_KROOT" "$dir" "$@"); then
            return 0
        fi
        [ -n "$missing" ] && [ -f "$deb" ] || die "kernel modules missing and no kernel .deb in $VM_DEBS: $missing"
        say "extracting kernel modules from $(basename "$deb"): $(echo $missing)"
        local pats=('*/modules.builtin')
        local m
        for m in $missing; do pats+=("*/$m.ko*" "*/${m//_/-}.ko*"); done
        # (tar fails when a pattern matches nothing, e.g. the `-` spelling: the next round
        # tells what is still missing.)
        dpkg-deb --fsys-tarfile "$deb" | tar -x -C "$VM_KROOT" --wildcards "${pats[@]}" 2>/dev/null || true
    done
    die "kernel modules still missing after extraction: $missing"
}

# vm_qemu_setup tcg|kvm MEM_MIB: exports qemu's library path and sets VM_QEMU_ARGS (machine,
# accelerator, memory, one vCPU, serial console on stdio, no reboot, the kernel).
vm_qemu_setup() {
    local accel=$1 mem=$2
    local accel_args=(-accel tcg)
    if [ "$accel" = kvm ]; then
        [ -w /dev/kvm ] || die "--kvm: /dev/kvm not usable here"
        accel_args=(-accel kvm -cpu host)
    fi
    export LD_LIBRARY_PATH="$VM_QROOT/usr/lib/x86_64-linux-gnu:$VM_QROOT/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    VM_QEMU_ARGS=("$VM_QEMU" -L "$VM_QROOT/usr/share/qemu" -L "$VM_QROOT/usr/share/seabios"
        -M pc "${accel_args[@]}" -m "$mem" -smp 1 -nographic -no-reboot -kernel "$VM_KERNEL")
}

# vm_pvh_kernel: boot the ELF vmlinux inside Debian's bzImage directly through its PVH entry
# (XEN_ELFNOTE_PHYS32_ENTRY) instead of the bzImage: no real-mode setup, no in-guest
# decompression — several seconds less per boot under TCG. Cached next to the kernel; sets
# VM_KERNEL. Falls back to the bzImage when no xz payload or no PVH note is found.
vm_pvh_kernel() {
    local elf=$VM_CACHE/vmlinux-$(basename "$VM_KERNEL" | sed 's/^vmlinuz-//')
    if [ ! -s "$elf" ]; then
        python3 - "$VM_KERNEL" "$elf.tmp" <<'PY' && mv "$elf.tmp" "$elf" || { rm -f "$elf.tmp"; say "no PVH vmlinux in $VM_KERNEL: booting the bzImage"; return 0; }
import lzma, struct, sys
data = open(sys.argv[1], "rb").read()
i = data.find(b"\xfd7zXZ\x00")
if i < 0:
    sys.exit(1)
elf = lzma.LZMADecompressor().decompress(data[i:])
# An ELF with the Xen PVH entry note (type 18) in a PT_NOTE segment.
if elf[:4] != b"\x7fELF" or struct.pack("<I", 18) + b"Xen\0" not in elf:
    sys.exit(1)
open(sys.argv[2], "wb").write(elf)
PY
    fi
    VM_KERNEL=$elf
}
