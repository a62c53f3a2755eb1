#!/usr/bin/env bash
# A bounded fuzzing run: each target for SECONDS (default 30), on a scratch copy of its
# seed corpus, then one line per target with the executions and whether it crashed.
#
#   fuzz/run.sh            # 30 s per target
#   fuzz/run.sh 300        # 5 min per target
#   fuzz/run.sh 60 oi_stream
#
# Needs the nightly toolchain and cargo-fuzz (see fuzz/README.md). The build goes to
# fuzz/target (never the main workspace's target dir); what libFuzzer adds to the corpus
# goes to fuzz/scratch/ and crash inputs to fuzz/artifacts/, both ignored by git.
set -uo pipefail

FUZZ_DIR="$(cd "$(dirname "$0")" && pwd)"
SECONDS_PER_TARGET="${1:-30}"
shift || true
TARGETS=("$@")
if [ ${#TARGETS[@]} -eq 0 ]; then
    TARGETS=(wire_decode oi_stream)
fi
case "$SECONDS_PER_TARGET" in
    '' | *[!0-9]*) echo "usage: $0 [SECONDS] [TARGET...]" >&2; exit 2 ;;
esac

cd "$FUZZ_DIR/.." || exit 2
# A CARGO_TARGET_DIR set for the main workspace must not catch the sanitizer build.
export CARGO_TARGET_DIR="$FUZZ_DIR/target"
export CARGO_TERM_COLOR=never

cargo +nightly fuzz build || exit 2

status=0
summary=()
for target in "${TARGETS[@]}"; do
    scratch="$FUZZ_DIR/scratch/$target"
    log="$FUZZ_DIR/scratch/$target.log"
    rm -rf "$scratch"
    mkdir -p "$scratch"
    cp "$FUZZ_DIR/corpus/$target/"* "$scratch/"
    seeds=$(find "$FUZZ_DIR/corpus/$target" -type f | wc -l)
    seed_bytes=$(find "$FUZZ_DIR/corpus/$target" -type f -printf '%s\n' | awk '{ s += $1 } END { print s + 0 }')
    echo "== $target: $SECONDS_PER_TARGET s from $seeds seeds (log: $log)"
    cargo +nightly fuzz run "$target" "$scratch" -- \
        -max_total_time="$SECONDS_PER_TARGET" -print_final_stats=1 >"$log" 2>&1
    rc=$?
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)
    live=$(grep -a -o 'DONE .*corp: [0-9]*/[0-9A-Za-z]*' "$log" | sed 's/.*corp: //' | tail -n 1)
    entries=$(find "$scratch" -type f | wc -l)
    bytes=$(find "$scratch" -type f -printf '%s\n' | awk '{ s += $1 } END { print s + 0 }')
    if [ "$rc" -eq 0 ]; then
        verdict="no crash"
    else
        verdict="CRASHED (exit $rc): $(grep -a -o 'Test unit written to .*' "$log" | tail -n 1)"
        status=1
        tail -n 40 "$log"
    fi
    summary+=("$target: ${execs:-?} executions (${rate:-?}/s) in $SECONDS_PER_TARGET s, corpus $seeds seeds ($seed_bytes bytes) -> $entries files ($bytes bytes; live ${live:-?}), $verdict")
done

echo
printf '%s\n' "${summary[@]}"
exit "$status"
