#!/usr/bin/env bash
# The whole GPU check of the warp backend, in at most 8 minutes (the stages' limits add up
# to 445 s, the wheel install takes about 20), on a GPU machine that has
# PyTorch but not mujoco, gymnasium(-robotics), tyro or warp, and no network.
#
#   scripts/gpu_check.sh [WHEEL_DIR] [OUT_DIR]     # defaults: gpu_wheels, $OUT or gpu_check_out
#
# WHEEL_DIR holds what scripts/gpu_wheels.sh downloaded (split wheels are joined here).
# Every stage has its own time limit and records its result, failed or not, in
# OUT_DIR/gpu_check.json; its output goes to OUT_DIR/<stage>.log.
#   env      GPU, driver, torch and warp versions; warp's devices
#   parity   tests/test_warp_backend.py's state-parity, image and determinism tests on cuda
#   bench    looking bench env --backend warp, foveal, N = 2048 and 4096 (goal: 20,000 steps/s)
#   learner  looking bench learner, paper networks, batch 256 (goal: 300 updates/s)
#   train    a short cpu-demo run on --backend warp --num-worlds 1024: steps/s and updates/s
set -uo pipefail
WHEELS=${1:-gpu_wheels}
OUT_DIR=${2:-${OUT:-gpu_check_out}}
mkdir -p "$OUT_DIR"
START=$(date +%s)
cd "$(dirname "$0")/.."

# Join split wheels (their parts may sit in different transfer folders t1, t2, ...).
find "$WHEELS" -name '*.whl.part-aa' | while read -r first; do
  name=$(basename "${first%.part-aa}")
  find "$WHEELS" -name "$name.part-*" -printf '%f %p\n' | sort | cut -d' ' -f2- | xargs cat > "$WHEELS/$name"
done
SITE=${SITE:-/tmp/looking_site}
mapfile -t WHLS < <(find "$WHEELS" -name '*.whl')
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" "${WHLS[@]}" \
  > "$OUT_DIR/install.log" 2>&1 || { echo "wheel install failed; see $OUT_DIR/install.log"; tail -20 "$OUT_DIR/install.log"; exit 1; }
export PYTHONPATH="$PWD/src:$SITE${PYTHONPATH:+:$PYTHONPATH}"
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONUNBUFFERED=1
DEVICE=${DEVICE:-cuda}
python3 -c "import torch; assert torch.cuda.is_available()" 2>/dev/null || DEVICE=cpu  # a CPU rehearsal of this script
export LOOKING_TEST_WARP_DEVICE=$DEVICE
SMALL=${SMALL:-0}  # 1: tiny sizes, for rehearsing the script on a CPU

stage() {  # stage NAME SECONDS COMMAND...: run, log, record rc and seconds
  local name=$1 limit=$2; shift 2
  local t0; t0=$(date +%s)
  timeout "$limit" "$@" > "$OUT_DIR/$name.log" 2>&1
  local rc=$?
  echo "{\"stage\": \"$name\", \"rc\": $rc, \"seconds\": $(( $(date +%s) - t0 )), \"limit_s\": $limit}" >> "$OUT_DIR/stages.jsonl"
  echo "[$(( $(date +%s) - START ))s] $name rc=$rc"
}
: > "$OUT_DIR/stages.jsonl"

stage env 30 python3 - <<'PY'
import json, subprocess, torch, warp as wp, mujoco, mujoco_warp
wp.init()
try:
    smi = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total,driver_version", "--format=csv,noheader"], capture_output=True, text=True)
    gpu = smi.stdout.strip() or smi.stderr.strip()
except FileNotFoundError:
    gpu = "none (no nvidia-smi)"
print(json.dumps({"gpu": gpu, "torch": torch.__version__, "cuda": torch.version.cuda,
                  "warp": wp.__version__, "mujoco": mujoco.__version__, "mujoco_warp": "4.0.0",
                  "warp_devices": [str(d) for d in wp.get_devices()]}))
PY
if [ "$SMALL" = 1 ]; then N1=2; N2=4; STEPS=2; WORLDS=2; TRAIN_STEPS=40; else N1=2048; N2=4096; STEPS=20; WORLDS=1024; TRAIN_STEPS=250000; fi
stage parity 100 python3 -m pytest -q -p no:cacheprovider tests/test_warp_backend.py -k "same_physical or images_match or deterministic"
stage bench_$N1 90 python3 -m looking.cli bench env --backend warp --num-worlds $N1 --steps $STEPS --device "$DEVICE"
stage bench_$N2 60 python3 -m looking.cli bench env --backend warp --num-worlds $N2 --steps $STEPS --device "$DEVICE"
stage learner 45 python3 -m looking.cli bench learner --device "$DEVICE" --batch-size 256 --updates 20
# The run is stopped at 90 s by SIGINT (it checkpoints and writes summary.json).
stage train 120 timeout -s INT 90 python3 -m looking.cli train --preset cpu-demo --backend warp --num-worlds $WORLDS \
  --device "$DEVICE" --total-env-steps $TRAIN_STEPS --no-progress --run-dir "$OUT_DIR/train_run"

python3 - "$OUT_DIR" <<'PY'
import json, pathlib, sys
out = pathlib.Path(sys.argv[1])
def last_json(name):
    try:
        text = (out / f"{name}.log").read_text()
        return json.loads(text[text.index("{"):]) if name != "env" else json.loads(text.strip().splitlines()[-1])
    except Exception as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
stages = [json.loads(l) for l in (out / "stages.jsonl").read_text().splitlines() if l.strip()]
result = {"stages": stages}
for s in stages:
    name = s["stage"]
    if name == "parity":
        result[name] = (out / "parity.log").read_text().strip().splitlines()[-1:]
    elif name == "train":
        summary = out / "train_run" / "summary.json"
        result[name] = json.loads(summary.read_text()) if summary.exists() else {"error": "no summary.json"}
    else:
        result[name] = last_json(name)
(out / "gpu_check.json").write_text(json.dumps(result, indent=2))
print(json.dumps(result, indent=2)[:6000])
PY
rm -rf "$OUT_DIR/train_run/checkpoints"  # large; the summary and logs stay
echo "gpu_check done in $(( $(date +%s) - START )) s"
