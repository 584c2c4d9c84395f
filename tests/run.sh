#!/usr/bin/env bash
# The whole test suite: installs what the tests need (tests/setup.sh), checks format and
# lints, then runs every test (unit, integration, property, differential against cantools,
# fuzz corpora, SocketCAN in a qemu VM).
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
cargo test --profile suite
