#!/usr/bin/env bash
# Fuzzing with cargo-fuzz (libFuzzer) on the stable toolchain.
#
#   bash scripts/fuzz.sh build            build every target (what CI runs)
#   bash scripts/fuzz.sh run [SECONDS] [TARGET...]
#                                         fuzz each target for SECONDS (default 300)
#   bash scripts/fuzz.sh test             cargo test in fuzz/: replays fuzz/regressions/ and
#                                         runs tests/known_issues.rs (fail until fixed)
#   bash scripts/fuzz.sh list             print the targets
#
# Environment:
#   FUZZ_SANITIZER   address (default) or none: `none` builds faster and runs ~2x faster
#                    but catches only panics, aborts, hangs and out-of-memory.
#   FUZZ_JOBS        targets fuzzed at once by `run` (default 1; the machines have 2 cores).
#   FUZZ_TIMEOUT     seconds one input may take before it counts as a hang (default 10).
#   FUZZ_ARGS        extra libFuzzer flags for `run`, e.g. "-max_len=8192".
#   HORIZON_FUZZ_STRICT=1  also fail on the known issues the targets tolerate by default
#                    (fuzz/regressions/*/README.md); `test` is always strict.
#   HORIZON_FUZZ_SLOW=1    `test` also replays the slow-* inputs.
#
# Triage: `cargo run --release --example show -- <target> <file>` in fuzz/ decodes an
# input and runs its check (HORIZON_FUZZ_TRACE=1 prints every engine call).
#
# cargo-fuzz passes -Z flags, which need a nightly rustc; RUSTC_BOOTSTRAP=1 lets the
# stable one accept them. Corpora go to fuzz/corpus/<target> and crashes to
# fuzz/artifacts/<target> (both ignored by git); minimised inputs worth keeping belong in
# fuzz/regressions/<target>/.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"

export RUSTC_BOOTSTRAP=1
SANITIZER="${FUZZ_SANITIZER:-address}"
JOBS="${FUZZ_JOBS:-1}"
TIMEOUT="${FUZZ_TIMEOUT:-10}"
TARGETS=(expr engine plot)
# Builds with another sanitizer go to their own directory, so that switching does not
# rebuild everything (nor overwrite a binary another run is using).
FUZZ_FLAGS=(--sanitizer "$SANITIZER")
[ "$SANITIZER" != address ] && FUZZ_FLAGS+=(--target-dir "target/sanitizer-$SANITIZER")

need_cargo_fuzz() {
    if ! cargo fuzz --version >/dev/null 2>&1; then
        echo "fuzz.sh: installing cargo-fuzz" >&2
        cargo install cargo-fuzz --locked
    fi
}

build() {
    need_cargo_fuzz
    cargo fuzz build "${FUZZ_FLAGS[@]}"
}

# Fuzzes one target for $1 seconds; the log goes to fuzz/artifacts/<target>/fuzz.log.
run_one() {
    local secs="$1" target="$2"
    local corpus="corpus/$target" seeds="seeds/$target"
    mkdir -p "$corpus" "artifacts/$target"
    local dirs=("$corpus")
    [ -d "$seeds" ] && dirs+=("$seeds")
    local extra=()
    [ -f "dict/$target.dict" ] && extra+=("-dict=dict/$target.dict")
    # plot: a function oscillating far faster than the grid costs up to the scene's
    # refinement budget and leaves that many segments of noise for the engine (seconds at
    # large grids; fuzz/regressions/plot/README.md), so timeouts are recorded in
    # fuzz/artifacts/plot/ and fuzzing goes on.
    [ "$target" = plot ] && extra+=(-fork=1 -ignore_timeouts=1)
    local log="artifacts/$target/fuzz.log"
    echo "fuzz.sh: $target for ${secs}s (log: fuzz/$log)"
    local rc=0
    # shellcheck disable=SC2086
    cargo fuzz run "${FUZZ_FLAGS[@]}" "$target" "${dirs[@]}" -- \
        -max_total_time="$secs" -timeout="$TIMEOUT" -rss_limit_mb=4096 \
        -print_final_stats=1 "${extra[@]}" ${FUZZ_ARGS:-} >"$log" 2>&1 || rc=$?
    local runs
    runs=$(grep -Eo 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -Eo '[0-9]+$' || true)
    # Fork mode (FUZZ_ARGS=-fork=1 ...) prints no final stats: take the last "#N" line.
    [ -z "$runs" ] && runs=$(grep -Eo '^#[0-9]+' "$log" | tail -n 1 | tr -d '#' || true)
    # In fork mode libFuzzer exits 70 at the end if any input timed out, even with
    # -ignore_timeouts=1: for plot that is the known slowness, not a failure.
    local stats timeouts=0
    stats=$(grep -Eo 'oom/timeout/crash: [0-9]+/[0-9]+/[0-9]+' "$log" | tail -n 1 || true)
    if [ -n "$stats" ]; then
        timeouts=$(echo "$stats" | cut -d' ' -f2 | cut -d/ -f2)
        if [ "$target" = plot ] && [ "$rc" -eq 70 ] && [ "${stats##*/}" = 0 ]; then
            rc=0
        fi
    fi
    if [ "$rc" -eq 0 ] && [ "$timeouts" -gt 0 ]; then
        echo "fuzz.sh: $target: $timeouts slow inputs (> ${TIMEOUT}s) in fuzz/artifacts/$target/"
    fi
    if [ "$rc" -eq 0 ]; then
        echo "fuzz.sh: $target: ok, ${runs:-?} executions"
    else
        echo "fuzz.sh: $target: FAILED (exit $rc) after ${runs:-?} executions; see fuzz/$log" >&2
        grep -E '^(thread|panicked|==[0-9]+==|SUMMARY|artifact_prefix|Test unit written)' "$log" \
            | head -20 >&2 || true
    fi
    return "$rc"
}

run() {
    local secs="${1:-300}"
    shift || true
    local targets=("$@")
    [ ${#targets[@]} -eq 0 ] && targets=("${TARGETS[@]}")
    build
    local failed=0 pids=() t
    for t in "${targets[@]}"; do
        run_one "$secs" "$t" &
        pids+=($!)
        if [ ${#pids[@]} -ge "$JOBS" ]; then
            wait "${pids[0]}" || failed=1
            pids=("${pids[@]:1}")
        fi
    done
    for p in "${pids[@]}"; do
        wait "$p" || failed=1
    done
    return "$failed"
}

case "${1:-}" in
    build) build ;;
    run)
        shift
        run "$@"
        ;;
    test) cargo test --release ;;
    list) printf '%s\n' "${TARGETS[@]}" ;;
    *)
        sed -n '2,28p' "$0" >&2
        exit 2
        ;;
esac
