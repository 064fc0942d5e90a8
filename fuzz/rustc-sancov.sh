#!/bin/sh
# RUSTC_WRAPPER for coverage-guided fuzzing on stable Rust (no nightly, no -Z flags): adds
# LLVM's SanitizerCoverage (inline 8-bit counters, PC table, compare tracing — what libFuzzer
# reads, as cargo-fuzz sets it) and `--cfg fuzzing` to the crates under test only: crowntwin,
# the fuzz targets (with overflow checks), and the parsers they drive (mcap, toml: coverage only).
# Every other dependency builds
# uninstrumented, which keeps the build short and the coverage map on our code.
# Usage: RUSTC_WRAPPER=fuzz/rustc-sancov.sh cargo build --release --manifest-path fuzz/Cargo.toml
rustc="$1"
shift
name=""
ctype=""
prev=""
for a in "$@"; do
  if [ "$prev" = "--crate-name" ]; then name="$a"; fi
  if [ "$prev" = "--crate-type" ]; then ctype="$a"; fi
  prev="$a"
done
# The fuzz target `mcap` shares its crate name with the mcap library: tell them apart by type.
if [ "$name" = mcap ] && [ "$ctype" = bin ]; then name=mcap_target; fi
sancov="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 -Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table -Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing"
case "$name" in
  # Our code: coverage, and debug assertions and overflow checks (an overflow is a finding).
  crowntwin | crowntwin_fuzz | datagram | tagmap | csvlog | mcap_target | scene)
    # shellcheck disable=SC2086
    exec "$rustc" "$@" $sancov -Cdebug-assertions -Coverflow-checks
    ;;
  # The parsers we drive: coverage only, built as the shipped binary builds them (release
  # arithmetic). With overflow checks the mcap crate's LinearReader panics on a chunk whose
  # records overrun it (linear_reader.rs:745, `compressed_remaining -=`); in release it wraps and
  # the next read fails cleanly (tests/bad_input.rs keeps that input), which is what ships.
  mcap | toml | toml_parser | toml_datetime)
    # shellcheck disable=SC2086
    exec "$rustc" "$@" $sancov
    ;;
  *) exec "$rustc" "$@" ;;
esac
