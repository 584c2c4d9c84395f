#!/usr/bin/env bash
# packaging/toolchain.sh: what packaging/build.sh needs, installed once, as the user who
# builds: Debian's cross linkers and qemu-user, dpkg-dev and lintian (apt, with sudo
# unless root); the Rust standard library for the gateway targets (that user's rustup);
# cargo-deb (crates.io, into that user's ~/.cargo/bin). Idempotent: what is there
# already is kept.
set -euo pipefail
say() { echo "toolchain: $*" >&2; }
sudo=
[ "$(id -u)" = 0 ] || sudo=sudo

pkgs=()
for p in gcc-aarch64-linux-gnu gcc-arm-linux-gnueabihf qemu-user-static dpkg-dev lintian binutils; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || pkgs+=("$p")
done
if [ ${#pkgs[@]} -gt 0 ]; then
  say "installing Debian packages: ${pkgs[*]}"
  $sudo apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${pkgs[@]}" >/dev/null
fi

targets=(x86_64-unknown-linux-gnu aarch64-unknown-linux-gnu armv7-unknown-linux-gnueabihf aarch64-unknown-linux-musl)
installed=$(rustup target list --installed)
for t in "${targets[@]}"; do
  grep -qx "$t" <<<"$installed" || { say "adding the Rust target $t"; rustup target add "$t"; }
done

# Pinned: the package layout (the unit's path, the maintainer scripts) is this version's.
cargo_deb_version=3.8.0
if ! cargo deb --version 2>/dev/null | grep -qx "cargo-deb $cargo_deb_version"; then
  say "installing cargo-deb $cargo_deb_version from crates.io"
  cargo install --quiet --locked cargo-deb --version "$cargo_deb_version"
fi
