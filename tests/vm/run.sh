#!/usr/bin/env bash
# tests/vm/run.sh [--out DIR] SCRIPT [FILE...]
#
# Runs SCRIPT (with sh) on a Linux that has SocketCAN and vcan0 up: a small qemu VM
# (software emulation, TCG) booting Debian's stock kernel with an initramfs of busybox,
# can-utils and the project's release binaries. SCRIPT runs in a folder holding config/,
# dbc/ and models/, with the binaries on PATH; FILE... are copied to $IN (/in) and
# whatever SCRIPT writes to $OUT (/out) is copied back to DIR (default: ./vm-out).
# Exits with SCRIPT's exit status and shows its output.
#
# SIDESLIP_VM_ARCH=arm64 boots Debian's arm64 kernel on an emulated ARM board instead
# (qemu-system-aarch64 -M virt, a Cortex-A53). SIDESLIP_VM_DEB=PACKAGE.deb installs that
# package's files in the guest (dpkg-deb -x at /: /usr/bin, /etc/sideslip,
# /usr/share/sideslip) instead of the build tree's binaries, config/, dbc/ and models/.
#
# Where the host kernel itself has vcan (a developer's laptop, as root), an amd64 script
# without a package runs natively instead; set SIDESLIP_VM=qemu to force the VM,
# SIDESLIP_VM=native to require native. In CI the kernel has no CAN, so it is always the
# VM; a VM that cannot boot is a failure.
#
# Everything comes from Debian packages, each named (packaging/install-lib.sh): on the
# host qemu-system-x86 or qemu-system-arm, cpio and binutils (strip); for the guest
# linux-image-amd64 or linux-image-arm64, busybox-static, can-utils, for arm64 libc6 and
# libgcc-s1, downloaded when missing and cached under ~/.cache/sideslip/vm keyed by
# package version and architecture; every cached file is checked against its package's
# md5sums at each run (a damaged cache is fetched again).
set -euo pipefail

say() { echo "vm: $*" >&2; }
die() { say "error: $*"; exit 2; }

out_dir=vm-out
if [ "${1:-}" = "--out" ]; then
  [ $# -ge 2 ] || die "--out needs a directory"
  out_dir=$2
  shift 2
fi
[ $# -ge 1 ] || die "usage: tests/vm/run.sh [--out DIR] SCRIPT [FILE...]"
script=$1
shift
[ -f "$script" ] || die "script $script does not exist"
for f in "$@"; do [ -e "$f" ] || die "file $f does not exist"; done

repo=$(cd "$(dirname "$0")/../.." && pwd)
cache="${SIDESLIP_CACHE:-$HOME/.cache/sideslip}/vm"
mkdir -p "$cache" "$out_dir"
out_dir=$(cd "$out_dir" && pwd)
garch=${SIDESLIP_VM_ARCH:-amd64}
case $garch in amd64|arm64) ;; *) die "SIDESLIP_VM_ARCH=$garch: expected amd64 or arm64" ;; esac
deb=${SIDESLIP_VM_DEB:-}
bins=()
if [ -n "$deb" ]; then
  [ -f "$deb" ] || die "SIDESLIP_VM_DEB=$deb does not exist"
  darch=$(dpkg-deb -f "$deb" Architecture) || die "$deb is not a Debian package"
  [ "$darch" = "$garch" ] || die "$deb is for $darch, the guest is $garch (SIDESLIP_VM_ARCH)"
else
  [ "$garch" = amd64 ] || die "an $garch guest runs a package: set SIDESLIP_VM_DEB"
  # The binaries under test: SIDESLIP_BIN_DIR (the test harness sets it to its own
  # build's), else target/release.
  bin_dir=${SIDESLIP_BIN_DIR:-$repo/target/release}
  for b in sideslip-sim sideslip sideslipd; do
    [ -x "$bin_dir/$b" ] && bins+=("$bin_dir/$b")
  done
  [ ${#bins[@]} -gt 0 ] || die "no binaries in $bin_dir: run cargo build --release first"
fi
tools=(candump cansend canplayer cangen cansequence)

native_ok() {
  [ "${SIDESLIP_VM:-}" = qemu ] && return 1
  [ "$garch" = amd64 ] && [ -z "$deb" ] || return 1
  [ "$(id -u)" = 0 ] || return 1
  command -v candump >/dev/null || return 1
  if ! ip link show vcan0 >/dev/null 2>&1; then
    modprobe vcan 2>/dev/null || true
    ip link add dev vcan0 type vcan 2>/dev/null || return 1
  fi
  ip link set up vcan0 2>/dev/null
}

if native_ok; then
  say "host kernel has vcan: running natively"
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  mkdir -p "$work/in" "$work/run"
  for f in "$@"; do cp -r "$f" "$work/in/"; done
  for d in config dbc models; do [ -d "$repo/$d" ] && cp -r "$repo/$d" "$work/run/"; done
  set +e
  (cd "$work/run" && IN="$work/in" OUT="$out_dir" PATH="$bin_dir:$PATH" sh "$(cd "$(dirname "$script")" && pwd)/$(basename "$script")")
  rc=$?
  exit $rc
fi
[ "${SIDESLIP_VM:-}" = native ] && die "SIDESLIP_VM=native, but this kernel has no vcan"

# --- host tools -------------------------------------------------------------------
install_prefix=vm
# shellcheck source=packaging/install-lib.sh
. "$repo/packaging/install-lib.sh"
if [ "$garch" = amd64 ]; then
  need_debs qemu-system-x86 cpio binutils
  qemu=(qemu-system-x86_64 -accel tcg -cpu max)
  console=ttyS0
  # The result on a second serial port, apart from the console.
  result_tty=/dev/ttyS1
else
  need_debs qemu-system-arm cpio binutils
  qemu=(qemu-system-aarch64 -accel tcg -M virt -cpu cortex-a53)
  console=ttyAMA0
  # The board has one serial port: the result shares it with the console.
  result_tty=/dev/ttyAMA0
  if ! dpkg --print-foreign-architectures | grep -qx "$garch"; then
    say "adding the Debian architecture $garch (the guest's packages)"
    dpkg --add-architecture "$garch"
    apt-get update -qq >&2 || die "apt-get update failed"
  fi
fi
"${qemu[0]}" --version >/dev/null || die "${qemu[0]} does not run"

# --- Debian packages for the guest, cached by version -------------------------------
pkg_version() { apt-cache policy "$1:$garch" 2>/dev/null | awk '/Candidate:/{print $2}'; }
kernel_pkg() { apt-cache depends "linux-image-$garch:$garch" 2>/dev/null | awk '/Depends: linux-image-[0-9]/{sub(/:.*/, "", $2); print $2; exit}'; }
kpkg=$(kernel_pkg)
if [ -z "$kpkg" ]; then
  apt-get update -qq >&2 || die "apt-get update failed"
  kpkg=$(kernel_pkg)
fi
[ -n "$kpkg" ] || die "cannot find the kernel package behind linux-image-$garch"

fetch() { # package -> extracted dir on stdout, its files checked against the package's md5sums
  local pkg=$1 ver dir
  ver=$(pkg_version "$pkg")
  [ -n "$ver" ] || die "no candidate version for Debian package $pkg:$garch"
  dir="$cache/$pkg-$ver-$garch"
  if [ ! -f "$dir/.complete" ] || ! verify "$dir"; then
    say "downloading $pkg:$garch $ver"
    rm -rf "$dir" && mkdir -p "$dir/deb"
    # apt checks the download against the signed archive's hash.
    (cd "$dir/deb" && apt-get download -qq "$pkg:$garch=$ver" >/dev/null 2>&1) || die "apt-get download $pkg:$garch=$ver failed"
    dpkg-deb -x "$dir"/deb/*.deb "$dir/root" || die "cannot unpack $pkg"
    dpkg-deb -e "$dir"/deb/*.deb "$dir/control" || die "cannot unpack $pkg's control files"
    rm -rf "$dir/deb"
    touch "$dir/.complete"
    verify "$dir" || die "$pkg:$garch $ver: the unpacked files do not match its md5sums"
  fi
  echo "$dir/root"
}
verify() { # dir: every file the package lists in its md5sums has its bytes
  [ -s "$1/control/md5sums" ] && (cd "$1/root" && md5sum --quiet --status -c ../control/md5sums) 2>/dev/null
}
kroot=$(fetch "$kpkg")
bbroot=$(fetch busybox-static)
curoot=$(fetch can-utils)
kver=${kpkg#linux-image-}
vmlinuz="$kroot/boot/vmlinuz-$kver"
[ -f "$vmlinuz" ] || die "no kernel image in $kpkg"
mods="$kroot/lib/modules/$kver/kernel"

# --- initramfs ----------------------------------------------------------------------
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
root="$work/root"
mkdir -p "$root"/{bin,sbin,dev,proc,sys,tmp,in,out,work,lib/modules,usr/bin}
cp "$bbroot/bin/busybox" "$root/bin/busybox"
for m in net/can/can.ko net/can/can-raw.ko drivers/net/can/dev/can-dev.ko drivers/net/can/vcan.ko; do
  [ -f "$mods/$m" ] || die "kernel module $m missing from $kpkg"
  cp "$mods/$m" "$root/lib/modules/"
done
copy_with_libs() { # binary
  # Without debug info: the guest unpacks its initramfs under TCG, where the binaries'
  # debug info made a boot take 11 s instead of 5.
  # (A script, such as nroff, is copied as it is.)
  strip --strip-debug -o "$root/usr/bin/$(basename "$1")" "$1" 2>/dev/null || cp "$1" "$root/usr/bin/"
  copy_libs "$1"
}
copy_libs() { # binary: the host's shared libraries it needs
  { ldd "$1" 2>/dev/null || true; } | awk '{for (i=1;i<=NF;i++) if ($i ~ /^\//) print $i}' | while read -r lib; do
    mkdir -p "$root$(dirname "$lib")"
    [ -f "$root$lib" ] || cp -L "$lib" "$root$lib"
  done
}
if [ "$garch" = amd64 ]; then
  for b in "${bins[@]}"; do copy_with_libs "$b"; done
  for t in "${tools[@]}"; do
    [ -x "$curoot/usr/bin/$t" ] || die "can-utils lacks $t"
    copy_with_libs "$curoot/usr/bin/$t"
  done
else
  # The host's ldd cannot read foreign binaries: the guest's C library and libgcc_s
  # (Rust's unwinder) from Debian, what the package's Depends names.
  libc=$(fetch libc6)
  libgcc=$(fetch libgcc-s1)
  mkdir -p "$root/lib/aarch64-linux-gnu"
  for l in ld-linux-aarch64.so.1 libc.so.6 libm.so.6; do
    cp -L "$libc/lib/aarch64-linux-gnu/$l" "$root/lib/aarch64-linux-gnu/" || die "libc6:$garch lacks $l"
  done
  ln -s aarch64-linux-gnu/ld-linux-aarch64.so.1 "$root/lib/ld-linux-aarch64.so.1"
  cp -L "$libgcc/lib/aarch64-linux-gnu/libgcc_s.so.1" "$root/lib/aarch64-linux-gnu/" || die "libgcc-s1:$garch lacks libgcc_s.so.1"
  for t in "${tools[@]}"; do
    [ -x "$curoot/usr/bin/$t" ] || die "can-utils lacks $t"
    cp "$curoot/usr/bin/$t" "$root/usr/bin/"
  done
fi
if [ -n "$deb" ]; then
  say "installing $(basename "$deb")'s files in the guest"
  dpkg-deb -x "$deb" "$root" || die "cannot unpack $deb"
  # amd64: the host is the guest's architecture, so its libraries serve; and its man
  # (man-db, groff-base's formatter, col): `man sideslipd` on the installed package.
  if [ "$garch" = amd64 ]; then
    for b in "$root"/usr/bin/side*; do copy_libs "$b"; done
    need_debs man-db groff-base bsdextrautils
    for t in man preconv tbl nroff groff troff grotty col locale; do
      copy_with_libs "/usr/bin/$t"
    done
    mkdir -p "$root/etc" "$root/usr/share" "$root/var/cache/man"
    cp /etc/manpath.config "$root/etc/"
    cp -r /etc/groff "$root/etc/"
    cp -r /usr/share/groff "$root/usr/share/"
  fi
else
  for d in config dbc models; do [ -d "$repo/$d" ] && cp -r "$repo/$d" "$root/work/"; done
fi
for f in "$@"; do cp -r "$f" "$root/in/"; done
cp "$script" "$root/script.sh"
cat > "$root/init" <<'INIT'
#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/usr/bin:/bin:/sbin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev 2>/dev/null
mount -t tmpfs tmp /tmp
for m in can can-raw can-dev vcan; do insmod /lib/modules/$m.ko || echo "vm: insmod $m failed"; done
ip link set lo up
ip link add dev vcan0 type vcan && ip link set up vcan0 || echo "vm: cannot create vcan0"
echo "vm: booted in $(cut -d' ' -f1 /proc/uptime) s"
cd /work
IN=/in OUT=/out sh /script.sh
rc=$?
{
  echo "SIDESLIP-VM-OUT-BEGIN"
  # Compressed: the emulated serial port carries about 150 kB/s.
  tar -C /out -cf - . | gzip -1 | base64
  echo "SIDESLIP-VM-OUT-END"
  echo "SIDESLIP-VM-EXIT $rc"
} > @RESULT_TTY@
sync
poweroff -f
INIT
sed -i "s|@RESULT_TTY@|$result_tty|" "$root/init"
chmod +x "$root/init" "$root/bin/busybox"
(cd "$root" && find . | cpio -o -H newc --quiet | gzip -1) > "$work/initrd.gz"

# --- boot ---------------------------------------------------------------------------
say "booting $kpkg under qemu (TCG)"
start=$(date +%s.%N)
set +e
args=(-m "${SIDESLIP_VM_MEM:-1024}" -smp 1 -display none -monitor none -no-reboot -nic none
  -kernel "$vmlinuz" -initrd "$work/initrd.gz" -append "console=$console quiet loglevel=3 panic=-1")
if [ "$result_tty" = /dev/ttyS1 ]; then
  timeout "${SIDESLIP_VM_TIMEOUT:-900}" "${qemu[@]}" "${args[@]}" -serial stdio -serial "file:$work/result" </dev/null
  qrc=$?
else
  # One port: keep it all, show all but the result's block.
  timeout "${SIDESLIP_VM_TIMEOUT:-900}" "${qemu[@]}" "${args[@]}" -serial stdio </dev/null \
    | tee "$work/result" | awk '/SIDESLIP-VM-OUT-BEGIN/{skip=1} !skip{print} /SIDESLIP-VM-OUT-END/{skip=0}'
  qrc=${PIPESTATUS[0]}
fi
set -e
end=$(date +%s.%N)
say "VM ran for $(awk -v a="$start" -v b="$end" 'BEGIN{printf "%.1f", b-a}') s"
[ -f "$work/result" ] || die "the VM produced no result (qemu exit $qrc)"
rc=$(tr -d '\r' <"$work/result" | awk '/^SIDESLIP-VM-EXIT/{print $2}')
[ -n "$rc" ] || die "the VM did not finish the script (qemu exit $qrc; timeout?)"
awk '/^SIDESLIP-VM-OUT-BEGIN/{on=1;next} /^SIDESLIP-VM-OUT-END/{on=0} on' "$work/result" | tr -d '\r' | base64 -d | tar -C "$out_dir" -xzf - \
  || die "cannot unpack the VM's /out"
exit "$rc"
