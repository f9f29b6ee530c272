#!/usr/bin/env bash
# Download, on a machine with a package registry, the wheels that scripts/gpu_check.sh
# installs on a GPU machine without one, and split those too big to travel in one piece.
#
#   scripts/gpu_wheels.sh [PYTHON_VERSION] [DIR]      # defaults: 3.12 (the GPU image's), gpu_wheels
#
# The GPU image has PyTorch, numpy, matplotlib, tensorboard, tqdm, scipy, pytest, absl-py,
# etils and rich, but not what is listed below. Wheels over PART_MB are split into
# NAME.whl.part-aa, -ab, ... (gpu_check.sh joins them), and the files are sorted into
# DIR/t1, DIR/t2, ...: one folder per transfer to the GPU machine, each under its 64 MiB limit
# with the repository beside it (send them in consecutive calls while the machine is warm,
# naming the folder in the call's carry, the last one with the check itself).
set -euo pipefail
PY=${1:-3.12}
DIR=${2:-gpu_wheels}
PART_MB=${PART_MB:-50}
PACKAGES=(
  mujoco==4.0.1 mujoco-core==4.0.1 glfw PyOpenGL
  gymnasium==1.4.0 farama-notifications gymnasium-robotics==1.4.2
  tyro docstring-parser shtab typeguard
  warp-lang==1.20.1 mujoco-warp==4.0.0
)
mkdir -p "$DIR"
python3 -m pip download -q --no-deps --only-binary=:all: --python-version "$PY" --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
  --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d "$DIR" "${PACKAGES[@]}"
for whl in "$DIR"/*.whl; do
  if [ "$(stat -c %s "$whl")" -gt $((PART_MB * 1024 * 1024)) ]; then
    split -b "${PART_MB}M" "$whl" "$whl.part-"
    rm "$whl"
  fi
done
# Sort the files into transfer folders of at most PART_MB + 8 MiB each, biggest first.
python3 - "$DIR" "$PART_MB" <<'PY'
import os, sys
d, limit = sys.argv[1], (int(sys.argv[2]) + 8) * 2**20
files = sorted(((os.path.getsize(os.path.join(d, f)), f) for f in os.listdir(d) if os.path.isfile(os.path.join(d, f))), reverse=True)
groups = []
for size, name in files:
    for g in groups:
        if g[0] + size <= limit:
            g[0] += size; g[1].append(name); break
    else:
        groups.append([size, [name]])
for i, (size, names) in enumerate(groups, 1):
    folder = os.path.join(d, f"t{i}")
    os.makedirs(folder, exist_ok=True)
    for n in names:
        os.replace(os.path.join(d, n), os.path.join(folder, n))
    print(f"transfer {i}: {folder} ({size / 2**20:.0f} MiB, {len(names)} files)")
PY
