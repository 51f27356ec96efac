#!/usr/bin/env bash
# The prepared GPU check (issue 5), sized to finish in under 8 minutes on one GPU:
# the physics tests with CUDA present (the CUDA-vs-CPU checks run instead of skipping),
# then bench.py on CUDA at R=5 (B = 25, 750, 2250) and R=10 (B = 25).
# Usage: bash scripts/gpu_check.sh [OUT_DIR]    (figures land in OUT_DIR/gpu-bench.json)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-${OUT:-.}}
mkdir -p "$out"
py=${PYTHON:-python}
$py -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name())"
timeout 180 $py -m pytest -q tests/physics/test_devices.py tests/physics/test_invariants.py
timeout 240 $py scripts/bench.py --device cuda --quick --repeats 2 --no-genome \
  --cases 5x25,5x750,5x2250,10x25 | tee "$out/gpu-bench.json"
