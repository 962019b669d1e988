#!/usr/bin/env bash
# Regenerates docs/images/<kind>.png: a screenshot of the Rerun viewer showing a real run of each
# kind with its blueprint, on a headless machine: Xvfb, Mesa lavapipe (Vulkan on the CPU), and
# the viewer's own screenshot call over its gRPC control API. See HOWTO.md.
#   docs/images/snap.sh                 every kind
#   docs/images/snap.sh igd nav         some
# Needs (not needed by picket itself): apt-get install -y xvfb mesa-vulkan-drivers libegl1
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
py=${PYTHON:-$root/.venv/bin/python}
declare -A SCEN=([intercept]=eps_faults [siege]=siege_pair [igd]=igd_k1 [nav]=nav_counterexample_pesa
                 [vff]=vff_swarm)
kinds=("$@")
[ ${#kinds[@]} -eq 0 ] && kinds=(intercept siege igd nav vff)
tmp=$(mktemp -d)
Xvfb :97 -screen 0 1600x900x24 -nolisten tcp >"$tmp/xvfb.log" 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true; rm -rf "$tmp"' EXIT
port=19876
for k in "${kinds[@]}"; do
  s=${SCEN[$k]:?unknown kind $k}
  "$py" -m launch_scripts.cli run "$s" --out "$tmp/runs" --run-id "$k" >"$tmp/$k.run.log" 2>&1 || true
  rrd="$tmp/runs/$k/recording.rrd"
  DISPLAY=:97 WGPU_BACKEND=vulkan XDG_RUNTIME_DIR=$tmp setsid "$root/.venv/bin/rerun" --bind 127.0.0.1 \
    --port $port --window-size 1600x900 "$rrd" >"$tmp/$k.rerun.log" 2>&1 &
  pid=$!
  "$py" - "rerun+http://127.0.0.1:$port/proxy" "$here/$k.png" <<'PY'
import sys, time
from rerun.experimental import ViewerClient
url, out = sys.argv[1], sys.argv[2]
deadline = time.monotonic() + 60
while True:
    try:
        v = ViewerClient.connect(url)
        break
    except Exception:
        if time.monotonic() > deadline:
            raise
        time.sleep(0.5)
while True:
    st = v.get_state()
    if st.recordings and not st.loading:
        break
    if time.monotonic() > deadline:
        raise SystemExit("the recording did not load")
    time.sleep(0.5)
tick = next(t for t in st.recordings[0].timelines if t.name == "tick")
v.set_time("tick", sequence=tick.end, play_state="paused")
time.sleep(8)  # let the start-up toast fade and the views draw
v.save_screenshot(out)
print("saved", out, "at tick", tick.end)
PY
  kill -- -$pid 2>/dev/null || true
  wait $pid 2>/dev/null || true
  port=$((port + 1))
done
