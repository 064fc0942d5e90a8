#!/bin/sh
# RUSTC_WRAPPER for coverage-guided fuzzing on stable Rust (no nightly, no -Z flags): adds
# LLVM's SanitizerCoverage (inline 8-bit counters, PC table, compare tracing — what libFuzzer
# reads, as cargo-fuzz sets it) and `--cfg fuzzing` to the crates under test only: crowntwin,
# the fuzz targets, and the parsers they drive (mcap, toml). Every other dependency builds
# uninstrumented, which keeps the build short and the coverage map on our code.
# Usage: RUSTC_WRAPPER=fuzz/rustc-sancov.sh cargo build --release --manifest-path fuzz/Cargo.toml
rustc="$1"
shift
name=""
prev=""
for a in "$@"; do
  if [ "$prev" = "--crate-name" ]; then name="$a"; fi
  prev="$a"
done
case "$name" in
  crowntwin | crowntwin_fuzz | datagram | tagmap | csvlog | mcap | scene | toml | toml_parser | toml_datetime)
    exec "$rustc" "$@" \
      -Cpasses=sancov-module \
      -Cllvm-args=-sanitizer-coverage-level=4 \
      -Cllvm-args=-sanitizer-coverage-inline-8bit-counters \
      -Cllvm-args=-sanitizer-coverage-pc-table \
      -Cllvm-args=-sanitizer-coverage-trace-compares \
      -Cdebug-assertions -Coverflow-checks \
      --cfg fuzzing
    ;;
  *) exec "$rustc" "$@" ;;
esac
