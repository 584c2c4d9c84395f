#!/usr/bin/env bash
# Runs every fuzz target for SECONDS (default 600) one after the other, then
# minimises each corpus (fuzz/corpus/<target>/, replayed by tests/suite/fuzz_corpora.rs).
# A crash stops the run and leaves its input in fuzz/artifacts/<target>/.
#   bash fuzz/run.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-600}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(candump_log dbc_decode pipeline_frames daemon_config model_file asc_log blf_log mf4_log)
export RUSTC_BOOTSTRAP=1
# LTO breaks the link of libFuzzer's coverage counters (undefined __sancov_gen_
# symbols): cargo fuzz builds without it, whatever the workspace's profile says (none
# since issue 36; kept so that a profile with LTO again cannot break the fuzz build).
export CARGO_PROFILE_RELEASE_LTO=false
cargo fuzz build
for t in "${targets[@]}"; do
    echo "== $t: ${secs} s"
    # New inputs go to the corpus (the first folder); the seeds are read only.
    seeds=()
    [ -d "seeds/$t" ] && seeds=("seeds/$t")
    mkdir -p "corpus/$t"
    cargo fuzz run "$t" "corpus/$t" "${seeds[@]}" -- -max_total_time="$secs" -rss_limit_mb=2048 -print_final_stats=1 2>&1 |
        grep -E '^#[0-9]+.*(DONE|NEW)|^stat::|Done [0-9]+ runs|ERROR|panicked' | tail -12
    cargo fuzz cmin "$t" "corpus/$t" 2>&1 | grep -E 'MERGE-OUTER: [0-9]+ new files' || true
done
