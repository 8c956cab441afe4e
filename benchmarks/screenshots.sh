#!/usr/bin/env bash
# What a person sees when replaying a trial: runs a successful and a failed trial on the simulated
# rig, serves each recording with rerun's web viewer on 127.0.0.1, photographs it with headless
# Chromium (software WebGL) and writes docs/recording-success.png and docs/recording-failure.png.
# Stops every process it started. Needs Debian's chromium package (apt-get install -y chromium).
#
#   bash benchmarks/screenshots.sh            # OUT=docs by default
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
OUT=${OUT:-docs}
PY=.venv/bin/python
CHROMIUM=${CHROMIUM:-chromium}
command -v "$CHROMIUM" >/dev/null || { echo "no $CHROMIUM: install Debian's chromium package (apt-get install -y chromium)" >&2; exit 1; }
RERUN=$("$PY" -c 'import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), "rerun"))')
WORK=$(mktemp -d)
server=""
cleanup() {
    if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
    rm -rf "$WORK"
}
trap cleanup EXIT

# One trial; prints its recording's path (the "recording: PATH" line of `ogrg trial`).
trial() {
    .venv/bin/ogrg trial --no-input --data-dir "$WORK/data" "$@" | tee /dev/stderr | sed -n 's/^recording: \([^ ]*\).*/\1/p'
}

# Serve one recording on free local ports, photograph it, stop the server.
shoot() {
    local recording=$1 picture=$2 web grpc
    read -r web grpc < <("$PY" -c 'import socket
s = [socket.socket() for _ in range(2)]
[x.bind(("127.0.0.1", 0)) for x in s]
print(*(x.getsockname()[1] for x in s))')
    "$RERUN" --serve-web --bind 127.0.0.1 --web-viewer-port "$web" --port "$grpc" "$recording" >"$WORK/server.log" 2>&1 &
    server=$!
    for _ in $(seq 1 100); do  # up to 20 s for the server to listen
        curl -fs -o /dev/null "http://127.0.0.1:$web/" && break
        kill -0 "$server" 2>/dev/null || { cat "$WORK/server.log" >&2; exit 1; }
        sleep 0.2
    done
    "$PY" benchmarks/screenshot_page.py --chromium "$CHROMIUM" \
        "http://127.0.0.1:$web/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A$grpc%2Fproxy" "$picture"
    kill "$server"
    wait "$server" 2>/dev/null || true
    server=""
}

success=$(trial --instruction "pass the mustard bottle below the sponge")
# The shipped RGS model reads this relation wrongly on the demo scene: a failure to look at.
failure=$(trial --task rgs --instruction "pass the mustard bottle below the sponge")
mkdir -p "$OUT"
shoot "$success" "$OUT/recording-success.png"
shoot "$failure" "$OUT/recording-failure.png"
