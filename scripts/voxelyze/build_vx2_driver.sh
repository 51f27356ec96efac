#!/usr/bin/env bash
# Build vx2_driver against a Voxelyze checkout (jonhiller/Voxelyze), outside this repository.
#   scripts/voxelyze/build_vx2_driver.sh /path/to/Voxelyze [OUT_DIR]
# Builds the library first if lib/libvoxelyze.0.9.a is missing (its makefile, without the
# -DPARDISO_5=1 flag, which needs a licensed solver). Writes OUT_DIR/vx2_driver
# (default: /tmp/torchsoft-voxelyze).
set -euo pipefail
VX=${1:?usage: build_vx2_driver.sh VOXELYZE_CHECKOUT [OUT_DIR]}
OUT=${2:-/tmp/torchsoft-voxelyze}
HERE=$(cd "$(dirname "$0")" && pwd)
[ -f "$VX/include/Voxelyze.h" ] || { echo "error: $VX has no include/Voxelyze.h" >&2; exit 2; }
if [ ! -f "$VX/lib/libvoxelyze.0.9.a" ]; then
  make -C "$VX" -j2 FLAGS="-O3 -std=c++11 -w -I./include"
fi
mkdir -p "$OUT"
g++ -O3 -std=c++11 -w -I"$VX/include" "$HERE/vx2_driver.cpp" "$VX/lib/libvoxelyze.0.9.a" -o "$OUT/vx2_driver"
echo "$OUT/vx2_driver"
