#!/usr/bin/env bash
# A real window under Xvfb: `crowntwin gui` starts on the default scene at 10x real time, draws
# for a few seconds and closes itself. Checks: the X server's own screenshot (xwd) of the
# window and the app's screenshot (PNG) are not blank, and the frame/real-time figures
# (perf.json) show frames drawn and the simulation keeping up. Installs what it needs on a
# fresh Debian/Ubuntu machine. Usage: [CROWNTWIN_BIN=path] .ci/gui_smoke.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/gui_smoke}
mkdir -p "$out"

need=()
command -v xvfb-run >/dev/null 2>&1 || need+=(xvfb xauth)
command -v xwd >/dev/null 2>&1 || need+=(x11-apps)
ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || need+=(mesa-vulkan-drivers)
{ ldconfig -p 2>/dev/null || true; } | grep -q 'libvulkan\.so\.1' || need+=(libvulkan1)
if [ ${#need[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo=sudo
    echo "gui_smoke: installing ${need[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

export CARGO_INCREMENTAL=${CARGO_INCREMENTAL:-0}
bin=${CROWNTWIN_BIN:-}
if [ -z "$bin" ]; then
    cargo build --release --quiet --bin crowntwin
    bin=${CARGO_TARGET_DIR:-target}/release/crowntwin
fi

# A private runtime dir silences a harmless Vulkan warning.
XDG_RUNTIME_DIR=$(mktemp -d)
export XDG_RUNTIME_DIR
rm -f "$out/window.png" "$out/root.xwd" "$out/perf.json"
xvfb-run -a -s "-screen 0 1280x720x24" bash -c '
    "$1" gui --speed 10 --exit-after 8 --screenshot "$2/window.png" --perf "$2/perf.json" &
    pid=$!
    sleep 6
    xwd -root -silent -out "$2/root.xwd" || true
    wait "$pid"
' _ "$bin" "$out"

python3 - "$out" <<'EOF'
import json, struct, sys, zlib

out = sys.argv[1]

def xwd_colours(path):
    """Distinct pixel values in an XWD dump of the root window (X11 XWDFileHeader, big-endian)."""
    d = open(path, "rb").read()
    h = struct.unpack(">25I", d[:100])
    header_size, width, height, bpp, bpl, ncolors = h[0], h[4], h[5], h[11], h[12], h[19]
    start = header_size + 12 * ncolors
    step = bpp // 8
    seen = set()
    for y in range(0, height, 4):
        row = d[start + y * bpl: start + y * bpl + width * step]
        for x in range(0, len(row) - step + 1, 4 * step):
            seen.add(row[x:x + step])
    return width, height, len(seen)

def png_colours(path):
    """Distinct RGBA values of an 8-bit RGBA PNG (unfiltered by hand: no PIL needed)."""
    d = open(path, "rb").read()
    assert d[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    i, idat, w = 8, b"", 0
    while i < len(d):
        n, kind = struct.unpack(">I4s", d[i:i + 8])
        body = d[i + 8:i + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and ctype == 6, "expected 8-bit RGBA"
        elif kind == b"IDAT":
            idat += body
        i += 12 + n
    raw, bpp, stride = zlib.decompress(idat), 4, 4 * w
    prev, seen, pos = bytearray(stride), set(), 0
    for y in range(h):
        f, line = raw[pos], bytearray(raw[pos + 1:pos + 1 + stride])
        pos += 1 + stride
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 1: line[x] = (line[x] + a) & 255
            elif f == 2: line[x] = (line[x] + b) & 255
            elif f == 3: line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        if y % 4 == 0:
            for x in range(0, stride, 16):
                seen.add(bytes(line[x:x + 4]))
        prev = line
    return w, h, len(seen)

w, h, n = xwd_colours(f"{out}/root.xwd")
print(f"gui_smoke: X server screenshot {w}x{h}, {n} distinct colours")
assert n > 50, "the X server shows a blank screen: the window did not draw"
w, h, n = png_colours(f"{out}/window.png")
print(f"gui_smoke: app screenshot {w}x{h}, {n} distinct colours")
assert w >= 1000 and h >= 600 and n > 50, "the app's screenshot is blank or too small"
p = json.load(open(f"{out}/perf.json"))
print("gui_smoke: {frames} frames, frame interval {frame_interval_mean_ms:.1f} ms mean / {frame_interval_p95_ms:.1f} ms p95, "
      "ui {ui_mean_ms:.1f} ms, sim {realtime_factor:.2f}x real time (asked {speed}x), {sim_time_s:.1f} s simulated, "
      "{overruns} overruns, {adapter}".format(**p))
assert p["frames"] > 10, "too few frames"
assert p["realtime_factor"] > 0.9 * p["speed"], "the simulation did not keep up while the GUI ran"
EOF
echo "gui_smoke: ok ($out)"
