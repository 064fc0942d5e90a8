#!/usr/bin/env bash
# The README's test command: installs what the tests need on a fresh machine, then runs them.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_INCREMENTAL=0
# The official MCAP reader (Python) checks the files crowntwin writes; asyncua is an
# independent OPC UA server the bridge tests connect to.
python3 -m pip install --quiet --disable-pip-version-check mcap asyncua >/dev/null 2>&1 ||
  python3 -m pip install --quiet --break-system-packages mcap asyncua
# Every target built once, then the bad-input suites under an address-space limit (`ulimit -v`,
# 16 GiB: the machine has 24): an unbounded read or an allocation sized from input fails the
# build instead of swapping the machine (each case's child runs under 4 GiB of its own too).
# Then every other target, as `--all-targets` would.
cargo test --release --all-targets --no-run
bad_input_suites=(bad_input bad_input_recording)
(
  ulimit -v $((16 * 1024 * 1024))
  cargo test --release --no-fail-fast $(printf -- '--test %s ' "${bad_input_suites[@]}")
)
others=()
for f in tests/*.rs; do
  n=$(basename "$f" .rs)
  [[ " ${bad_input_suites[*]} " == *" $n "* ]] || others+=(--test "$n")
done
cargo test --release --no-fail-fast --lib --bins --benches "${others[@]}"
# The layering rule (sim, control, data, identify, runtime never need the GUI or the OPC UA
# stack): the library and the binary build without the default features.
cargo check --release --no-default-features --lib --bins
# Coverage-guided fuzzing (libFuzzer on stable Rust) of the datagram, tag map, CSV and MCAP
# readers, scene and model TOML, expressions/units and sweep specs: 8 s a target, after a build
# of its own (the library's dependencies without the GUI and the 3D view once more, in
# $CARGO_TARGET_DIR/fuzz). .ci/fuzz.sh says
# how and what. CROWNTWIN_FUZZ=0 leaves it out.
if [ "${CROWNTWIN_FUZZ:-1}" != 0 ]; then bash .ci/fuzz.sh; fi
# The binary that `cargo test` just built. (A separate `cargo build` would rebuild the egui
# chain: dev-dependencies unify features differently.)
export CROWNTWIN_BIN=${CARGO_TARGET_DIR:-target}/release/crowntwin
# Official-reader check of a run's MCAP file.
out=$(mktemp -d)
"$CROWNTWIN_BIN" run scenes/thesis/follow_wave1_6bar_steel.toml --out "$out" >/dev/null
python3 .ci/check_mcap.py "$out/run.mcap"
# The FMU of the plant (FMI 2.0 co-simulation) through FMPy, installed in a venv: validation,
# crowntwin's own plant to 1e-9 at every step, Table 7.2 passive, the C ABI on bad calls, the
# tunable parameters changed between steps.
bash .ci/fmu.sh
# The Python package: `pip install ./python` on the build fmu.sh just made (only the extension
# compiles), in a venv, tests/python/test_package.py against the binary, and the notebook
# examples/mission.ipynb executed headless.
bash .ci/python.sh
# The CI sweep through a Ray head on loopback against the local engine (Ray installed in a venv).
bash .ci/sweep_ray.sh
bash .ci/gui_smoke.sh
