#!/usr/bin/env bash
# Coverage-guided fuzzing on stable Rust, a fixed short time per target.
#
# The targets in fuzz/ are libFuzzer targets (libfuzzer-sys, the engine cargo-fuzz runs). cargo-fuzz
# needs nightly only for its sanitizer flags; the coverage instrumentation libFuzzer steers by is
# LLVM's SanitizerCoverage pass, which stable rustc runs through `-Cpasses=sancov-module` and
# `-Cllvm-args`. fuzz/rustc-sancov.sh adds those flags to the crates under test only. No
# AddressSanitizer (nightly only): what is caught is a panic, an abort, an overflow
# (debug assertions and overflow checks are on), a timeout, or memory beyond -rss_limit_mb.
#
# Each target starts from its seeds in fuzz/corpus/<target> (copied: the run's findings stay
# in a temporary folder) and runs for CROWNTWIN_FUZZ_SECS seconds (default 8) each: the datagram,
# tag map, CSV, MCAP, scene/model, expression/unit and sweep-spec parsers (56 s in all);
# CROWNTWIN_FUZZ_TARGETS names a subset. Each passed `CROWNTWIN_FUZZ_SECS=150` with the default
# seed before it joined the list (the expression target's 150 s found a panic on a wide character
# and an exponential compile of a tower of powers: both fixed, both inputs in its corpus). A crash fails
# CI and leaves its input in $CARGO_TARGET_DIR/fuzz/artifacts.
#
# The mutations follow a fixed seed (CROWNTWIN_FUZZ_SEED, default 1): CI's short run is then
# the first part of what a longer local run with the same seed covered, so a commit that passed
# `CROWNTWIN_FUZZ_SECS=120 bash .ci/fuzz.sh` cannot fail CI by the luck of the draw (a random
# seed did, once, on the mcap crate's attachment parser). Exploratory runs take another seed or
# 0 (libFuzzer's random one) and a longer time; what they find goes into fuzz/corpus as a
# regression input with the fix.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${CROWNTWIN_FUZZ_SECS:-8}
seed=${CROWNTWIN_FUZZ_SEED:-1}
tdir=${CARGO_TARGET_DIR:-$PWD/target}/fuzz
# The versions the main crate is built and tested with; cargo adds libfuzzer-sys to them.
[ -e fuzz/Cargo.lock ] || cp Cargo.lock fuzz/Cargo.lock
RUSTC_WRAPPER="$PWD/fuzz/rustc-sancov.sh" cargo build --release --manifest-path fuzz/Cargo.toml --target-dir "$tdir" --bins
mkdir -p "$tdir/artifacts"
for t in ${CROWNTWIN_FUZZ_TARGETS:-datagram tagmap csvlog mcap scene expr sweepspec}; do
  work=$(mktemp -d)
  cp -r "fuzz/corpus/$t/." "$work/" 2>/dev/null || true
  "$tdir/release/$t" "$work" -max_total_time="$secs" -seed="$seed" -rss_limit_mb=2048 -timeout=10 \
    -max_len=65536 -print_final_stats=1 -artifact_prefix="$tdir/artifacts/$t-" 2>"$tdir/$t.log" ||
    { tail -40 "$tdir/$t.log"; echo "fuzz target $t failed: input in $tdir/artifacts"; exit 1; }
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$tdir/$t.log" | grep -o '[0-9]*$' || echo '?')
  cov=$(grep -o 'cov: [0-9]*' "$tdir/$t.log" | tail -1 || true)
  echo "fuzz $t: $runs runs in ${secs} s, $cov, corpus $(ls "$work" | wc -l) inputs"
  rm -rf "$work"
done
