#!/usr/bin/env bash
# Build vx2_driver against a Voxelyze checkout (jonhiller/Voxelyze), outside this repository.
#   scripts/voxelyze/build_vx2_driver.sh /path/to/Voxelyze [OUT_DIR]
# Compiles the library's sources together with the driver (about 20 s). It does not use the
# checkout's makefile, whose -DPARDISO_5=1 needs a licensed solver, nor the
# lib/libvoxelyze.0.9.a the checkout ships, which is not position-independent and so does
# not link into today's default PIE executables. Writes OUT_DIR/vx2_driver (default:
# /tmp/torchsoft-voxelyze).
set -euo pipefail
VX=${1:?usage: build_vx2_driver.sh VOXELYZE_CHECKOUT [OUT_DIR]}
OUT=${2:-/tmp/torchsoft-voxelyze}
HERE=$(cd "$(dirname "$0")" && pwd)
[ -f "$VX/include/Voxelyze.h" ] || { echo "error: $VX has no include/Voxelyze.h" >&2; exit 2; }
SOURCES=()
for name in Voxelyze VX_Voxel VX_External VX_Link VX_Material VX_MaterialVoxel \
            VX_MaterialLink VX_Collision VX_LinearSolver VX_MeshRender; do
  [ -f "$VX/src/$name.cpp" ] || { echo "error: $VX has no src/$name.cpp" >&2; exit 2; }
  SOURCES+=("$VX/src/$name.cpp")
done
mkdir -p "$OUT"
g++ -O3 -std=c++11 -w -I"$VX/include" "${SOURCES[@]}" "$HERE/vx2_driver.cpp" -o "$OUT/vx2_driver"
echo "$OUT/vx2_driver"
