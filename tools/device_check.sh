#!/usr/bin/env bash
# The GPU rows of `surround-reid bench tracker` and `surround-reid bench graph`, in one command on
# the device tool's GPU machine (no network there; see tools/README.md). Run from the repo root:
#
#   bash tools/device_check.sh            # as the device `run` command, with carry [".whl"]
#
# 1. a venv on the image's python3 (--system-site-packages, and the image's own site-packages
#    added by a .pth, so that torch, cv2, numpy, scipy come from the image), the wheels of .whl/
#    (tools/device_wheels.sh) installed with --no-index --no-deps
# 2. msg_defs/ built into that venv (tools/build_msgs.py); meanwhile one benchmark sequence is
#    simulated (surround-reid simulate --benchmark ... --only SEQ)
# 3. bench tracker (CPU rows, then cuda rows when torch sees a GPU), then bench graph on the bag
# The package runs from the checkout (PYTHONPATH, `python -m surround_reid_ros`): nothing is
# written into the repository. Tables and logs go to $OUT (at most 8 files).
#
# Dry run on a machine without a GPU (emulating the image with another interpreter):
#   PY=/tmp/emu-image/bin/python WHL=/tmp/whl311 OUT=/tmp/devout RATES=0.2 \
#     TRACKER_ARGS="--configs light --targets 1 4 --frames 2" JOBS=2 bash tools/device_check.sh
#
# Environment (defaults for the GPU machine):
#   PY            base interpreter (python3: the image's /opt/torch/.venv/bin/python3)
#   WHL           wheel folder (.whl)            OUT      result folder ($OUT, else ./device_out)
#   WORK          scratch: venv, build, bag (/tmp/surround_device, emptied first)
#   SEQ           benchmark sequence to simulate (crossing_03, the test split's first)
#   BAG           an existing bag to replay instead of simulating one
#   RATES         bench graph replay rates ("0.2 0.4 1.0")
#   GRAPH_ARGS    more bench graph options ("": one process; "--processes": one per node;
#                 "--layouts one processes": both, alternately, with their ratios)
#   TRACKER_ARGS  bench tracker options ("--configs light resnet50 --targets 1 4 8 16 --frames 6 --threads 3")
#   JOBS          parallel build jobs (nproc)
#   UNTIL=build   stop after the venv, msg_defs, the ROS smoke test and the bag (a dry run without torch)
#   TRACKER_TIMEOUT, GRAPH_TIMEOUT  seconds per bench step (180, 240)
set -euo pipefail

cd "$(dirname "$0")/.."
REPO=$PWD
PY=${PY:-python3}
WHL=${WHL:-.whl}
OUT=${OUT:-$REPO/device_out}
WORK=${WORK:-/tmp/surround_device}
SEQ=${SEQ:-crossing_03}
BAG=${BAG:-}
UNTIL=${UNTIL:-}
RATES=${RATES:-0.2 0.4 1.0}
GRAPH_ARGS=${GRAPH_ARGS:-}
TRACKER_ARGS=${TRACKER_ARGS:---configs light resnet50 --targets 1 4 8 16 --frames 6 --threads 3}
JOBS=${JOBS:-$(nproc)}
TRACKER_TIMEOUT=${TRACKER_TIMEOUT:-180}
GRAPH_TIMEOUT=${GRAPH_TIMEOUT:-240}
VENV=$WORK/venv
VPY=$VENV/bin/python

export PYTHONUNBUFFERED=1
export PYTHONPATH=$REPO${PYTHONPATH:+:$PYTHONPATH}
# a DDS domain of its own (the graph and the probe only talk to each other, on this host)
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$((RANDOM % 90 + 10))}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)

T0=$(date +%s)
STEP="start"
step() {
  STEP=$1
  echo
  echo "=== [$(date -u +%H:%M:%S) +$(($(date +%s) - T0))s] $STEP"
}
SIM_PID=""
SAMPLER=""
failed() {
  local rc=$?
  # background helpers of this script only (the simulation, the nvidia-smi sampler)
  for pid in $SIM_PID $SAMPLER; do kill "$pid" 2>/dev/null || true; done
  echo
  echo "!!! device_check FAILED in step '$STEP' (exit $rc) after $(($(date +%s) - T0))s; log: $OUT/log.txt"
  exit "$rc"
}
# run a command with its output in a log file; print the log's tail if it fails
logged() {
  local log=$1
  shift
  if ! "$@" >"$log" 2>&1; then
    echo "--- last lines of $log:"
    tail -40 "$log"
    return 1
  fi
}

main() {
  set -E
  trap failed ERR

  step "machine"
  echo "repo $REPO, out $OUT, work $WORK, python $PY, wheels $WHL, ROS_DOMAIN_ID $ROS_DOMAIN_ID"
  uname -srm
  echo "cpus $(nproc)"
  if command -v nvidia-smi >/dev/null; then nvidia-smi; else echo "no nvidia-smi here"; fi
  "$PY" -c 'import sys, cv2, numpy
print("python", sys.version.split()[0], sys.executable)
print("numpy", numpy.__version__, "cv2", cv2.__version__)
try:
    import torch
except ImportError as exc:  # only in a partial dry run (UNTIL=...): the benches need it
    print("torch NOT importable:", exc)
else:
    print("torch", torch.__version__, "cuda", torch.version.cuda, "available", torch.cuda.is_available(),
          "device", torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu")'
  if [ -e /dev/nvidiactl ] || [ -e /dev/nvidia0 ]; then  # a GPU machine: no point in CPU-only tables
    "$PY" -c 'import torch; raise SystemExit(0 if torch.cuda.is_available() else "torch sees no GPU")'
  fi
  for tool in cmake c++ cc; do command -v "$tool" >/dev/null || { echo "no $tool on PATH"; false; }; done
  cmake --version | sed -n 1p
  "$PY" -c 'import os, sysconfig
h = os.path.join(sysconfig.get_paths()["include"], "Python.h")
print("Python.h", h, "present" if os.path.exists(h) else "MISSING (msg_defs cannot build its Python bindings)")
raise SystemExit(0 if os.path.exists(h) else 1)'
  ls "$WHL"/*.whl >/dev/null || { echo "no wheels in $WHL: run tools/device_wheels.sh here, carry [\".whl\"]"; false; }

  step "venv + wheels"
  rm -rf "$WORK"
  mkdir -p "$WORK"
  "$PY" -m venv --without-pip --system-site-packages "$VENV"
  # the image's python3 is itself a venv (/opt/torch/.venv): --system-site-packages reaches only
  # the base interpreter's packages, so its own site-packages are added as well
  local site
  site=$("$VPY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  "$PY" -c 'import site, sys
for d in dict.fromkeys(site.getsitepackages()):
    print(f"import site; site.addsitedir({d!r})")' >"$site/_device_image.pth"
  cat "$site/_device_image.pth"
  logged "$WORK/pip.log" "$VPY" -m pip install --no-index --no-deps --no-compile --no-cache-dir "$WHL"/*.whl
  echo "installed $(ls "$WHL"/*.whl | wc -l) wheels into $VENV"
  "$VPY" -c 'import rclpy, rosbags, sensor_msgs.msg, cv2
print("rclpy + rosbags import in the venv; cv2 from", cv2.__file__)'

  if [ -z "$BAG" ]; then
    step "simulate $SEQ (in the background, while msg_defs builds)"
    "$VPY" -m surround_reid_ros simulate --benchmark "$WORK/bench" --only "$SEQ" --jobs 1 \
      >"$WORK/simulate.log" 2>&1 &
    SIM_PID=$!
  fi

  step "build msg_defs"
  logged "$OUT/build_msgs.log" "$VPY" tools/build_msgs.py --src msg_defs --build "$WORK/build/msg_defs" --jobs "$JOBS"
  logged "$OUT/build_tf2_msgs.log" "$VPY" tools/build_msgs.py --src tools/tf2_msgs --build "$WORK/build/tf2_msgs" \
    --jobs "$JOBS"
  tail -3 "$OUT/build_msgs.log"

  step "ROS smoke test (a GlobalTrackArray over Fast DDS, one process)"
  timeout 60 "$VPY" - <<'PYEOF'
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from surround_reid_msgs.msg import GlobalTrackArray

rclpy.init()
node = rclpy.create_node("device_check_smoke")
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
got = []
node.create_subscription(GlobalTrackArray, "/device_check/smoke", got.append, qos)
pub = node.create_publisher(GlobalTrackArray, "/device_check/smoke", qos)
deadline = time.monotonic() + 30
while not got and time.monotonic() < deadline:
    msg = GlobalTrackArray()
    msg.camera = "front"
    pub.publish(msg)
    rclpy.spin_once(node, timeout_sec=0.2)
print("rmw", rclpy.get_rmw_implementation_identifier(), "- received", len(got), "message(s), camera",
      got[0].camera if got else None)
node.destroy_node()
rclpy.shutdown()
raise SystemExit(0 if got else "no message came back over DDS")
PYEOF

  if [ -z "$BAG" ]; then
    step "wait for the simulation"
    if ! wait "$SIM_PID"; then
      SIM_PID=""
      tail -40 "$WORK/simulate.log"
      false
    fi
    SIM_PID=""
    tail -3 "$WORK/simulate.log"
    BAG=$(dirname "$(ls "$WORK"/bench/*/"$SEQ"/metadata.yaml)")
  fi
  echo "bag $BAG: $(du -sh "$BAG" | cut -f1)"
  if [ "$UNTIL" = build ]; then
    step "done (UNTIL=build: no benches)"
    return 0
  fi

  step "bench tracker $TRACKER_ARGS"
  "$VPY" -c 'import torch
print("torch", torch.__version__, "from", torch.__file__, "- cuda available:", torch.cuda.is_available())'
  # shellcheck disable=SC2086
  timeout -k 10 "$TRACKER_TIMEOUT" "$VPY" -m surround_reid_ros bench tracker $TRACKER_ARGS | tee "$OUT/bench_tracker.txt"

  step "bench graph --rates $RATES $GRAPH_ARGS"
  if command -v nvidia-smi >/dev/null; then
    # which processes hold the GPU while the graph runs (the node processes should, on cuda)
    (while sleep 5; do
       echo "--- $(date -u +%H:%M:%S)"
       nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader || true
       nvidia-smi --query-compute-apps=pid,used_memory,process_name --format=csv,noheader || true
     done) >"$OUT/gpu_during_graph.txt" 2>&1 &
    SAMPLER=$!
  fi
  # shellcheck disable=SC2086
  timeout -k 20 "$GRAPH_TIMEOUT" "$VPY" -m surround_reid_ros bench graph --bag "$BAG" --rates $RATES $GRAPH_ARGS \
    | tee "$OUT/bench_graph.txt"
  if [ -n "$SAMPLER" ]; then
    kill "$SAMPLER" 2>/dev/null || true
    SAMPLER=""
    awk -F', ' '/^[0-9]+ %/ { split($2, m, " "); if (m[1] + 0 > peak) { peak = m[1] + 0; util = $1 } }
                /^[0-9]+, / { pids[$1] = 1 }
                END { n = 0; for (p in pids) n++
                      printf "GPU while the graph ran: peak %d MiB in use (utilisation then %s), %d processes on it\n", peak, util, n }' \
      "$OUT/gpu_during_graph.txt"
  fi

  step "done"
  "$VPY" -m pip list --format=freeze 2>/dev/null >"$OUT/pip_freeze.txt" || true
  echo "device_check: OK in $(($(date +%s) - T0))s; tables in $OUT/bench_tracker.txt and $OUT/bench_graph.txt"
}

main "$@" 2>&1 | tee "$OUT/log.txt"
exit "${PIPESTATUS[0]}"
