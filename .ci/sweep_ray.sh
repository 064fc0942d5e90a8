#!/usr/bin/env bash
# Sweeps through Ray (docs/sweeps.md): installs Ray in a venv, starts a head on loopback with
# 2 CPUs, runs the CI sweep locally and through Ray and requires identical tables; kills a Ray
# worker mid-sweep and requires every cell exactly once; stops the head it started.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${CROWNTWIN_BIN:?set CROWNTWIN_BIN to the crowntwin binary}
spec=scenes/sweeps/00_ci_small.toml
work=$(mktemp -d)
venv=${CROWNTWIN_RAY_VENV:-$work/venv}
if [ -z "${CROWNTWIN_RAY_NETNS:-}" ]; then
  if [ ! -x "$venv/bin/ray" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check "ray[default]"
  fi
  # Ray's nodes announce the machine's primary interface address even with --node-ip-address
  # 127.0.0.1, and talk to themselves over it. The test runs in a network namespace of its own
  # that holds nothing but loopback, so every byte of it stays on 127.0.0.1.
  command -v ip >/dev/null || apt-get install -y -qq iproute2 >/dev/null
  export CROWNTWIN_RAY_VENV="$venv" CROWNTWIN_RAY_NETNS="$work" CROWNTWIN_BIN="$bin"
  exec unshare --net -- sh -c 'ip link set lo up && exec bash "$0"' "$(pwd)/.ci/sweep_ray.sh"
fi
# Ray 2.61 authenticates with a token by default: one for this head only, in the work folder.
export RAY_AUTH_TOKEN_PATH="$work/auth_token"
python3 -c 'import secrets; print(secrets.token_hex(32))' >"$RAY_AUTH_TOKEN_PATH"
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
# --block keeps `ray start` in the foreground: killing its pid stops this head (and only it).
"$venv/bin/ray" start --head --block --node-ip-address 127.0.0.1 --port "$port" --num-cpus 2 \
  --include-dashboard false --disable-usage-stats --temp-dir "$work/ray-tmp" >"$work/head.log" 2>&1 &
head_pid=$!
stop_head() {
  kill "$head_pid" 2>/dev/null || true
  wait "$head_pid" 2>/dev/null || true
  # This run's folder, and the outer one that holds the venv it installed.
  rm -rf "$work" "$CROWNTWIN_RAY_NETNS"
}
trap stop_head EXIT
ray_sweep() {
  "$bin" sweep "$spec" --engine ray --address "127.0.0.1:$port" --python "$venv/bin/python" "$@"
}
for _ in $(seq 60); do
  "$venv/bin/ray" status --address "127.0.0.1:$port" >/dev/null 2>&1 && break
  sleep 1
done

"$bin" sweep "$spec" --out "$work/local" --jobs 2
ray_sweep --out "$work/ray"
python3 .ci/compare_tables.py "$work/local" "$work/ray"

# Kill the worker running the first task (by the pid it records) while the sweep runs.
export CROWNTWIN_RAY_TRACE="$work/trace"
mkdir -p "$CROWNTWIN_RAY_TRACE"
ray_sweep --out "$work/ray_kill" --batch 2 &
sweep_pid=$!
for _ in $(seq 600); do
  pidfile=$(ls "$CROWNTWIN_RAY_TRACE"/*.pid 2>/dev/null | head -n 1 || true)
  [ -n "$pidfile" ] && break
  sleep 0.1
done
[ -n "$pidfile" ] || { echo "no Ray task started" >&2; exit 1; }
victim=$(basename "$pidfile" .pid)
kill -9 "$victim"
echo "killed Ray worker $victim running cells $(cat "$pidfile")"
wait "$sweep_pid"
unset CROWNTWIN_RAY_TRACE
python3 .ci/compare_tables.py "$work/local" "$work/ray_kill"
