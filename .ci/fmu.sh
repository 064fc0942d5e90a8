#!/usr/bin/env bash
# The FMU of the plant through FMPy (docs/fmu-and-python.md): builds the FMU's shared library in
# the same target folder, with the Python extension in the same cargo invocation (one set of
# features for the dependencies both share, so .ci/python.sh only links the wheel), exports FMUs of a model
# with custom effects (a force and a sensor term) and of a scene's model, and checks them with
# tests/python/fmu_check.py: FMPy's validation, every output at every step against crowntwin's
# own plant on a rig log and on a scene run (1e-9 relative), Table 7.2's passive figures
# through fmpy.simulate_fmu, and the C ABI's behaviour on bad calls (two instances, reset,
# states, bad parameter, non-finite input, diverging plant), and the tunable parameters changed
# between steps.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_INCREMENTAL=0
bin=${CROWNTWIN_BIN:?set CROWNTWIN_BIN to the crowntwin binary}
cargo build --release -p crowntwin-fmu -p crowntwin-py
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
venv=${CROWNTWIN_PY_VENV:-$work/venv}
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check fmpy numpy
py="$venv/bin/python"
check=tests/python/fmu_check.py

# A model with custom effects: a force on the stroke and a sensor term with a lag on WT002.
cat scenes/models/thesis.toml - >"$work/custom.toml" <<'TOML'

[[custom]]
name = "scored_rod"
kind = "force"
expression = "-k * v * abs(v)"
params = { k = "2000 N*s^2/m^2" }

[[custom]]
name = "hook_cell"
kind = "sensor"
channel = "wt002_hook_N"
expression = "x * (1 + gain) + offset"
lag = "tau"
[custom.params]
gain = { value = 0.02, min = -0.2, max = 0.2 }
offset = "15 N"
tau = "10 ms"
TOML
"$bin" fmu --model "$work/custom.toml" --out "$work/custom.fmu" \
  --reference ../shared/data/rig/april/passive_wave3_7bar.csv --seconds 40
"$py" $check exact "$work/custom.fmu" "$work" custom
"$py" $check api "$work/custom.fmu"
"$py" $check tunable "$work/custom.fmu" hook_cell.offset scored_rod.k

# A scene's model (rubber hose preset) against `crowntwin run`'s plant on that scene.
"$bin" fmu --scene scenes/thesis/follow_wave2_6bar_rubber.toml --out "$work/rubber.fmu" \
  --reference scenes/thesis/follow_wave2_6bar_rubber.toml --seconds 20
"$py" $check exact "$work/rubber.fmu" "$work" rubber

# Table 7.2's passive row through the FMU on the scenes' whole runs.
for cell in follow_wave1_6bar_steel:283 follow_wave3_7bar_steel:328 follow_wave2_6bar_rubber:403; do
  scene=${cell%%:*}
  "$bin" fmu --scene "scenes/thesis/$scene.toml" --out "$work/$scene.fmu" \
    --reference "scenes/thesis/$scene.toml" --seconds 1e9 >/dev/null
  "$py" $check passive "$work/$scene.fmu" "$work" "$scene" "${cell##*:}"
done
