#!/usr/bin/env bash
# The prepared GPU check (issue 5), sized to finish in under 8 minutes on one GPU:
# the kernel's registers, the physics tests with CUDA present (the CUDA-vs-CPU checks
# and the Triton-vs-eager checks run compiled instead of skipping or interpreting),
# then bench.py on CUDA: the Triton kernel at R=5 (B = 25, 750, 2250) and R=10, and
# the eager tensor path at R=5 B=750 for comparison, and a sweep of the kernel's launch
# shape (lanes per program, warps) at R=5 B=2250.
# Usage: bash scripts/gpu_check.sh [OUT_DIR]    (figures land in OUT_DIR/gpu-*.json)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-${OUT:-.}}
mkdir -p "$out"
py=${PYTHON:-python}
unset TRITON_INTERPRET
$py -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name())"
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm --format=csv || true
cap=$($py -c "import torch; m, n = torch.cuda.get_device_capability(); print(10 * m + n)")
timeout 60 $py scripts/triton_compile.py --arch "$cap" | tee "$out/gpu-registers.json"
timeout 200 $py -m pytest -q tests/physics/test_devices.py tests/physics/test_triton.py \
  tests/physics/test_invariants.py 2>&1 | tee "$out/gpu-tests.txt"
timeout 150 $py scripts/bench.py --device cuda --quick --repeats 3 --no-genome \
  --cases 5x25,5x750,5x2250,10x25,10x250 | tee "$out/gpu-bench.json"
timeout 60 $py scripts/bench.py --device cuda --backend eager --quick --repeats 1 --no-genome \
  --cases 5x750 | tee "$out/gpu-bench-eager.json"
for shape in "128 4" "256 4" "256 8" "512 8" "512 16"; do
  set -- $shape
  TORCHSOFT_TRITON_BLOCK=$1 TORCHSOFT_TRITON_WARPS=$2 timeout 60 $py scripts/bench.py \
    --device cuda --quick --repeats 2 --no-genome --cases 5x2250 > "$out/gpu-shape-$1-$2.json" \
    || echo "shape $1 $2 failed"
  grep -m1 evaluations_per_s "$out/gpu-shape-$1-$2.json" | sed "s/^/block $1 warps $2: /" || true
done
