#!/usr/bin/env bash
# packaging/build.sh ARCH...: the gateway builds of sideslip, from this source tree, all
# in one cargo invocation (the host's build scripts and proc macros built once):
#   amd64 | arm64 | armhf  -> target/debian/sideslip_VERSION-1_ARCH.deb (cargo-deb)
#   arm64-static           -> target/dist/sideslip-VERSION-aarch64-linux-musl.tar.xz: a
#                             static (musl) build, for gateways older than glibc 2.35,
#                             the package's files as a tree to unpack at /
# Built with the release profile, the one users get (Cargo.toml). Cross-builds need the
# toolchain of packaging/toolchain.sh (run it once). Prints the path of each thing made.
set -euo pipefail
cd "$(dirname "$0")/.."

die() { echo "packaging: error: $*" >&2; exit 2; }
[ $# -ge 1 ] || die "usage: packaging/build.sh amd64|arm64|armhf|arm64-static..."
target_of() {
  case $1 in
    amd64) echo x86_64-unknown-linux-gnu ;;
    arm64) echo aarch64-unknown-linux-gnu ;;
    armhf) echo armv7-unknown-linux-gnueabihf ;;
    arm64-static) echo aarch64-unknown-linux-musl ;;
    *) die "unknown architecture '$1': expected amd64, arm64, armhf or arm64-static" ;;
  esac
}
command -v cargo-deb >/dev/null || die "cargo-deb is missing: run packaging/toolchain.sh"
targets=()
for arch in "$@"; do
  t=$(target_of "$arch")
  rustup target list --installed 2>/dev/null | grep -qx "$t" \
    || die "the Rust standard library for $t is missing: run packaging/toolchain.sh"
  targets+=("$t")
done

# The conffile: the bench config with the gateway's interface and absolute paths (the
# same car, signals and settings; relative paths would resolve against /etc/sideslip).
conf=target/package/sideslipd.toml
mkdir -p target/package
{
  cat <<'HEAD'
# sideslipd's config on this gateway (a conffile of the sideslip package: an upgrade
# keeps your edits). It is the simulated car's profile: set your car's DBC files,
# model and [signals] (/usr/share/doc/sideslip/GUIDE.md, "Bring your own car"; profiles
# of real cars in /usr/share/sideslip/config/cars/). Check before (re)starting:
#   sideslipd --check-config /etc/sideslip/sideslipd.toml
# then: systemctl enable --now sideslipd   (after an edit: systemctl reload sideslipd)
HEAD
  sed -n '/^interface = /,$p' config/sideslipd.toml \
    | sed -e 's|^interface = "vcan0"|interface = "can0"|' \
          -e 's|"\.\./dbc/|"/usr/share/sideslip/dbc/|g' \
          -e 's|"\.\./models/|"/usr/share/sideslip/models/|g' \
          -e 's|^# state_file = "/var/lib/sideslip/state.json"|state_file = "/var/lib/sideslip/state.json"|'
} > "$conf.tmp"
grep -q '^interface = "can0"' "$conf.tmp" || die "config/sideslipd.toml: no interface = \"vcan0\" line to set to can0"
grep -q '"/usr/share/sideslip/models/' "$conf.tmp" || die "config/sideslipd.toml: no model under ../models/"
grep -q '^state_file = "/var/lib/sideslip/state.json"' "$conf.tmp" || die "config/sideslipd.toml: no '# state_file = \"/var/lib/sideslip/state.json\"' line to set"
if grep -n '"\.\./' "$conf.tmp" >&2; then die "config/sideslipd.toml: relative paths left in the conffile (above)"; fi
mv "$conf.tmp" "$conf"

cargo build --release --locked --bins $(printf -- '--target %s ' "${targets[@]}") >&2

# The man pages, from the clap definitions of this build (`sideslip man`), run on the
# host: natively, or under qemu-user for a foreign target (packaging/toolchain.sh). The
# pages are the same for every architecture; gzip -9n as Debian's policy asks.
man_pages() { # target
  local runner page man=target/package/man
  case $1 in
    x86_64-*) runner=() ;;
    aarch64-unknown-linux-gnu) runner=(qemu-aarch64-static -L /usr/aarch64-linux-gnu) ;;
    aarch64-unknown-linux-musl) runner=(qemu-aarch64-static) ;;
    armv7-*) runner=(qemu-arm-static -L /usr/arm-linux-gnueabihf) ;;
  esac
  rm -rf "$man" && mkdir -p "$man/man1" "$man/man8"
  "${runner[@]}" "target/$1/release/sideslip" man --out "$man/pages" >&2 || die "sideslip man ($1) failed"
  for page in "$man"/pages/*.[18]; do
    gzip -9n -c "$page" > "$man/man${page##*.}/$(basename "$page").gz"
  done
  rm -rf "$man/pages"
  [ -f "$man/man8/sideslipd.8.gz" ] || die "no sideslipd(8) page"
}

mkdir -p target/debian
for arch in "$@"; do
  target=$(target_of "$arch")
  man_pages "$target"
  if [ "$arch" = arm64-static ]; then
    # The same files as the arm64 package (one asset list, Cargo.toml), as a tree.
    # cargo-deb removes target/debian's package of the same name and architecture (the
    # arm64 one) whatever --output says: it works in a target folder of its own here,
    # which holds this build's binaries by a link.
    tdir=$(mktemp -d)
    ln -s "$PWD/target/$target" "$tdir/$target"
    deb=$tdir/sideslip-static.deb
    CARGO_TARGET_DIR=$tdir cargo deb --no-build --strip --target "$target" --output "$deb" >&2
    stage=$(mktemp -d)
    # The archive's root entry ./ becomes / where a root unpacks it (tar -C / -xJf):
    # mktemp's 0700 would lock every other user out of the gateway's whole tree.
    chmod 0755 "$stage"
    dpkg-deb -x "$deb" "$stage"
    version=$(dpkg-deb -f "$deb" Version)
    mkdir -p target/dist
    out=target/dist/sideslip-${version%-*}-aarch64-linux-musl.tar.xz
    tar -C "$stage" --owner=0 --group=0 --sort=name -cJf "$out" .
    rm -rf "$stage" "$tdir"
    echo "$out"
  else
    cargo deb --no-build --strip --target "$target" --output target/debian/ | tail -n 1
  fi
done
