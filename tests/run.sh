#!/usr/bin/env bash
# The whole test suite: installs what the tests need (tests/setup.sh), checks format and
# lints, then runs every test (unit, integration, property, differential against cantools,
# fuzz corpora, SocketCAN in a qemu VM, the gateway packages and the arm64 one on an
# emulated ARM board).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tests/setup.sh
# Everything setup.sh installed is now required: a test that would skip without it
# (plain `cargo test` on a fresh clone) fails instead.
export SIDESLIP_REQUIRE_SETUP=1
cargo fmt --check
# --workspace: the fuzz targets (fuzz/, a member) still build; running them needs
# cargo-fuzz (fuzz/run.sh), their corpora are replayed by tests/suite/fuzz_corpora.rs.
cargo clippy --profile suite --workspace --all-targets -- -D warnings
# The gateway packages, built as a user builds them (README, "Install on a gateway"):
# tests/suite/packaging.rs reads them, tests/vm/main.rs boots the arm64 one on an
# emulated ARM board.
bash packaging/toolchain.sh
for arch in amd64 arm64 armhf arm64-static; do
  bash packaging/build.sh "$arch" >/dev/null
done
cargo test --profile suite
