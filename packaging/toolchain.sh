#!/usr/bin/env bash
# packaging/toolchain.sh: what packaging/build.sh needs, installed once, as the user who
# builds: Debian's C compilers, linkers and C libraries for the host and the gateway
# targets, qemu-user, dpkg-dev, lintian and xz (apt, with sudo unless root); the Rust
# standard library for the gateway targets (that user's rustup); cargo-deb (crates.io,
# into that user's ~/.cargo/bin). Idempotent: what is there already is kept.
#
# It proves itself before it says done: a tiny program is built by cargo for every
# target, linked, and run (natively, or under qemu-user); a piece that is missing is an
# error naming its package and the command that installs it.
set -euo pipefail
cd "$(dirname "$0")/.."
install_prefix=toolchain
# shellcheck source=packaging/install-lib.sh
. packaging/install-lib.sh

# Every package by name: gcc-*-linux-gnu* only Recommend their C library (Scrt1.o,
# crti.o, libc.so), without which no binary links; the host's gcc only Recommends libc6-dev.
host_debs=(gcc libc6-dev binutils)
cross_debs=(gcc-aarch64-linux-gnu binutils-aarch64-linux-gnu libc6-dev-arm64-cross
  gcc-arm-linux-gnueabihf binutils-arm-linux-gnueabihf libc6-dev-armhf-cross)
tool_debs=(qemu-user-static dpkg-dev lintian xz-utils)
need_debs "${host_debs[@]}" "${cross_debs[@]}" "${tool_debs[@]}"

targets=(x86_64-unknown-linux-gnu aarch64-unknown-linux-gnu armv7-unknown-linux-gnueabihf aarch64-unknown-linux-musl)
installed=$(rustup target list --installed)
for t in "${targets[@]}"; do
  grep -qx "$t" <<<"$installed" || { install_say "adding the Rust target $t"; rustup target add "$t"; }
done

# Pinned: the package layout (the unit's path, the maintainer scripts) is this version's.
cargo_deb_version=3.8.0
if ! cargo deb --version 2>/dev/null | grep -qx "cargo-deb $cargo_deb_version"; then
  install_say "installing cargo-deb $cargo_deb_version from crates.io"
  cargo install --quiet --locked cargo-deb --version "$cargo_deb_version"
fi
cargo deb --version 2>/dev/null | grep -qx "cargo-deb $cargo_deb_version" \
  || install_die "cargo-deb $cargo_deb_version does not run after cargo install: cargo install --locked cargo-deb --version $cargo_deb_version"

# --- the proof: hello, built, linked and run for each target --------------------------
# Inside target/ so that cargo reads this repository's .cargo/config.toml (the cross
# linkers), as the real builds do; a workspace of its own.
check=target/toolchain-check
# Built anew each time: a cached binary would prove nothing of the linker today.
rm -rf "$check"
mkdir -p "$check/src"
cat > "$check/Cargo.toml" <<'TOML'
[package]
name = "toolchain-check"
version = "0.1.0"
edition = "2021"

[workspace]
TOML
echo 'fn main() { println!("ok {}", std::env::consts::ARCH); }' > "$check/src/main.rs"

# What each target needs, by Debian package, for the error message.
pkgs_for() {
  case $1 in
    x86_64-unknown-linux-gnu) echo "${host_debs[*]}" ;;
    aarch64-unknown-linux-gnu | aarch64-unknown-linux-musl) echo "gcc-aarch64-linux-gnu binutils-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user-static" ;;
    armv7-unknown-linux-gnueabihf) echo "gcc-arm-linux-gnueabihf binutils-arm-linux-gnueabihf libc6-dev-armhf-cross qemu-user-static" ;;
  esac
}
for t in "${targets[@]}"; do
  log=$(mktemp)
  if ! cargo build --quiet --release --target "$t" --manifest-path "$check/Cargo.toml" \
    --target-dir "$check/target" >"$log" 2>&1; then
    cat "$log" >&2
    install_die "cannot build and link a program for $t (above); it needs the Debian packages $(pkgs_for "$t") and the Rust target: ${install_sudo:+sudo }apt-get install --no-install-recommends $(pkgs_for "$t") && rustup target add $t"
  fi
  rm -f "$log"
  exe=$check/target/$t/release/toolchain-check
  case $t in
    x86_64-*) run=("$exe") ; want="ok x86_64" ;;
    aarch64-unknown-linux-gnu) run=(qemu-aarch64-static -L /usr/aarch64-linux-gnu "$exe") ; want="ok aarch64" ;;
    aarch64-unknown-linux-musl) run=(qemu-aarch64-static "$exe") ; want="ok aarch64" ;;
    armv7-*) run=(qemu-arm-static -L /usr/arm-linux-gnueabihf "$exe") ; want="ok arm" ;;
  esac
  got=$("${run[@]}" 2>&1) || true
  [ "$got" = "$want" ] || install_die "the $t program does not run (${run[*]}: '$got', expected '$want'); it needs $(pkgs_for "$t"): ${install_sudo:+sudo }apt-get install --no-install-recommends $(pkgs_for "$t")"
done
for p in lintian dpkg-deb xz readelf; do
  "$p" --version >/dev/null 2>&1 || install_die "$p does not run: ${install_sudo:+sudo }apt-get install --no-install-recommends ${tool_debs[*]} binutils"
done
install_say "ok: ${targets[*]} build, link and run; cargo-deb $cargo_deb_version, lintian, dpkg-deb, xz"
