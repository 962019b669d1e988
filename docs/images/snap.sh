#!/usr/bin/env bash
# Regenerates docs/images/rerun_viewer.png: a screenshot of the Rerun viewer on a headless machine
# (CPU Vulkan through Mesa lavapipe; the viewer's own screenshot call). See HOWTO.md.
# Needs: apt-get install -y mesa-vulkan-drivers libegl1   (not needed by picket itself)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
py=${PYTHON:-$root/.venv/bin/python}
tmp=$(mktemp -d)
"$root/.venv/bin/picket" run "${1:-eps_straight}" --out "$tmp/runs" >/dev/null 2>&1 || true
rrd=$(ls "$tmp"/runs/*/recording.rrd)
port=19876
WGPU_BACKEND=vulkan XDG_RUNTIME_DIR=$tmp setsid "$root/.venv/bin/rerun" --headless --bind 127.0.0.1 \
  --port $port --window-size 1600x900 "$rrd" >"$tmp/rerun.log" 2>&1 &
pid=$!
trap 'kill -- -$pid 2>/dev/null || true; rm -rf "$tmp"' EXIT
"$py" - "rerun+http://127.0.0.1:$port/proxy" "$here/rerun_viewer.png" <<'PY'
import sys, time
from rerun.experimental import ViewerClient
url, out = sys.argv[1], sys.argv[2]
for _ in range(60):
    try:
        v = ViewerClient.connect(url)
        break
    except Exception:
        time.sleep(1)
for _ in range(60):
    st = v.get_state()
    if st.recordings and not st.loading:
        break
    time.sleep(1)
tick = next(t for t in st.recordings[0].timelines if t.name == "tick")
v.set_time("tick", sequence=tick.end, play_state="paused")
time.sleep(8)  # let the start-up toast fade
v.save_screenshot(out)
print("saved", out, "at tick", tick.end)
PY
