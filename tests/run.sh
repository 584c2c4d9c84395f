#!/usr/bin/env bash
# The whole test suite: installs what the tests need (tests/setup.sh, and the gateway
# toolchain of packaging/toolchain.sh), checks format and lints, builds the gateway
# packages, then runs every test (unit, integration, property, differential against
# cantools, fuzz corpora, SocketCAN in a qemu VM, the gateway packages and the arm64 one
# on an emulated ARM board). Prints each step's time at the end, passed or not.
set -euo pipefail
cd "$(dirname "$0")/.."

steps=()
start=$(date +%s)
# step NAME COMMAND...: runs COMMAND, noting its time under NAME.
step() {
  local name=$1 t0 rc=0
  shift
  t0=$(date +%s)
  echo "tests/run.sh: $name" >&2
  "$@" || rc=$?
  steps+=("$(printf '%5d s  %s%s' $(($(date +%s) - t0)) "$name" "$([ $rc = 0 ] || echo "  (failed: exit $rc)")")")
  return $rc
}
report() {
  echo "tests/run.sh: step times" >&2
  for s in "${steps[@]}"; do echo "  $s" >&2; done
  printf '%5d s  in all\n' $(($(date +%s) - start)) | sed 's/^/  /' >&2
}
trap report EXIT

step "setup (tests/setup.sh)" bash tests/setup.sh
# A compiler cache (sccache, Debian's; installed by setup.sh) keyed by each crate's
# source and flags: a rerun of the suite on this machine, even from a fresh clone,
# compiles only what changed (the dependencies of all five builds come from the cache).
# SIDESLIP_SCCACHE=0 turns it off.
if [ "${SIDESLIP_SCCACHE:-1}" != 0 ]; then
  export RUSTC_WRAPPER=sccache SCCACHE_DIR="${SIDESLIP_CACHE:-$HOME/.cache/sideslip}/sccache"
  export SCCACHE_CACHE_SIZE=${SCCACHE_CACHE_SIZE:-20G}
  sccache --stop-server >/dev/null 2>&1 || true
  sccache --start-server >/dev/null
  stats() { sccache --show-stats 2>/dev/null | grep -E '^(Compile requests|Cache hits|Cache misses|Non-cacheable compilations) ' | sed 's/^/  sccache: /' >&2; }
  trap 'stats; sccache --stop-server >/dev/null 2>&1; report' EXIT
fi
step "gateway toolchain (packaging/toolchain.sh)" bash packaging/toolchain.sh
# Everything setup.sh installed is now required: a test that would skip without it
# (plain `cargo test` on a fresh clone) fails instead.
export SIDESLIP_REQUIRE_SETUP=1
step "cargo fmt --check" cargo fmt --check
# The gateway packages, built as a user builds them (README, "Install on a gateway"),
# all four in one cargo invocation (the host's build scripts and proc macros shared):
# tests/suite/packaging.rs reads them, tests/vm/main.rs boots the arm64 and amd64 ones.
step "packages (packaging/build.sh, 4 targets)" bash packaging/build.sh amd64 arm64 armhf arm64-static
# --workspace: the fuzz targets (fuzz/, a member) still build; running them needs
# cargo-fuzz (fuzz/run.sh), their corpora are replayed by tests/suite/fuzz_corpora.rs.
step "cargo clippy" cargo clippy --release --workspace --all-targets -- -D warnings
# The host build for the tests with --target, like the amd64 package's: the two share
# every dependency that the tests' features (dev-dependencies) leave alone.
step "cargo test --release" cargo test --release --target "$(rustc -vV | awk '/^host:/{print $2}')"
