#!/usr/bin/env bash
# The whole test suite: installs what the tests need (tests/setup.sh), checks format and
# lints, then runs every test (unit, integration, property, differential against cantools,
# fuzz corpora, SocketCAN in a qemu VM).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tests/setup.sh
cargo fmt --check
cargo clippy --release --all-targets -- -D warnings
# The fuzz targets still build (running them needs cargo-fuzz: fuzz/run.sh); their
# corpora are replayed by tests/fuzz_corpora.rs below.
(cd fuzz && cargo check --quiet)
cargo test --release
