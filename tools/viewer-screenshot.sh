#!/usr/bin/env bash
# Screenshot of a recording in the Rerun web viewer.
#
#   tools/viewer-screenshot.sh FILE.rrd OUT.png [--size WxH] [--wait SECONDS]
#
# Serves FILE.rrd with `rerun --serve-web` on 127.0.0.1 (free ports), opens
# the web viewer in headless Chromium (Debian's `chromium` package, WebGL by
# SwiftShader), waits until it has drawn and saves OUT.png. Needs the rerun
# command of rerun-sdk 0.36 (RERUN, default: `rerun` on the PATH, else the
# test venv's) and chromium (CHROMIUM, default /usr/bin/chromium; Debian:
# apt-get install chromium).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
if [ $# -lt 2 ]; then
    sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
fi
rrd=$1 out=$2
shift 2
[ -f "$rrd" ] || { echo "viewer-screenshot: $rrd: no such file" >&2; exit 2; }
rerun_cmd=${RERUN:-$(command -v rerun || echo "$HOME/.cache/grainlogic-venv/bin/rerun")}
[ -x "$rerun_cmd" ] || { echo "viewer-screenshot: no rerun command (set RERUN)" >&2; exit 2; }
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
web=$(free_port) grpc=$(free_port)
log=$(mktemp)
# In a session of its own, so that the server and whatever it starts (the
# pip package's `rerun` is a wrapper that starts the real binary) stop together.
setsid "$rerun_cmd" --serve-web --bind 127.0.0.1 --web-viewer-port "$web" --port "$grpc" "$rrd" >"$log" 2>&1 &
server=$!
stop() {
    kill -- -"$server" 2>/dev/null || true
    for _ in $(seq 20); do kill -0 -- -"$server" 2>/dev/null || break; sleep 0.1; done
    kill -9 -- -"$server" 2>/dev/null || true
    wait "$server" 2>/dev/null || true
    rm -f "$log"
}
trap stop EXIT
for _ in $(seq 100); do
    grep -q "Hosting a web-viewer" "$log" && break
    kill -0 $server 2>/dev/null || { cat "$log" >&2; exit 1; }
    sleep 0.1
done
url="http://127.0.0.1:$web/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A$grpc%2Fproxy"
python3 "$here/viewer-screenshot.py" "$url" "$out" ${CHROMIUM:+--chromium "$CHROMIUM"} "$@"
echo "$out"
