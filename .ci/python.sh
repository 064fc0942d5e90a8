#!/usr/bin/env bash
# The Python package (docs/python.md): `pip install ./python` in a fresh venv (maturin builds the
# wheel in the workspace's target folder; the crowntwin-py crate shares the dependency build of
# the FMU's crate: .ci/fmu.sh builds both in one cargo invocation, so only the extension links
# here), with NumPy, pandas, matplotlib, pytest and nbconvert beside it; runs
# tests/python/test_package.py against the crowntwin binary, and executes the notebook
# examples/mission.ipynb headless.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_INCREMENTAL=0
export CROWNTWIN_BIN=${CROWNTWIN_BIN:?set CROWNTWIN_BIN to the crowntwin binary}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
venv=${CROWNTWIN_PY_VENV:-$work/venv}
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check numpy pandas matplotlib pytest nbconvert nbformat ipykernel
py="$venv/bin/python"
# `pip install ./python`, as a user installs it: maturin builds the wheel with cargo on the
# workspace (target/ or $CARGO_TARGET_DIR), release profile, and pip installs it.
start=$(date +%s)
"$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall ./python
echo "python.sh: pip install ./python (wheel built and installed) in $(($(date +%s) - start)) s"
# From outside the checkout: the installed package, not python/crowntwin/.
(cd "$work" && "$py" -c 'import crowntwin, sys; print("crowntwin", crowntwin.version(), "from", crowntwin.__file__)')
"$py" -m pytest -q -p no:cacheprovider tests/python/test_package.py
start=$(date +%s)
"$venv/bin/jupyter" nbconvert --to notebook --execute --ExecutePreprocessor.timeout=1800 \
  --output-dir "$work" examples/mission.ipynb
echo "python.sh: examples/mission.ipynb executed in $(($(date +%s) - start)) s"
