#!/usr/bin/env bash
# Build the paper-era command-line voxelyze (reads a VXA file, writes a fitness XML) from a
# checkout of ncheney/morphological-innovation-protection, outside this repository.
#   scripts/voxelyze/build_vx1.sh /path/to/morphological-innovation-protection [OUT_DIR]
# Writes OUT_DIR/voxelyze (default: /tmp/torchsoft-voxelyze). Run: voxelyze -f FILE.vxa
set -euo pipefail
REPO=${1:?usage: build_vx1.sh MIP_CHECKOUT [OUT_DIR]}
OUT=${2:-/tmp/torchsoft-voxelyze}
SRC="$REPO/voxcad-code-2014/Voxelyze"
MAIN="$REPO/voxcad-code-2014/voxelyzeMain/main.cpp"
[ -f "$SRC/VX_Sim.cpp" ] && [ -f "$MAIN" ] || { echo "error: $REPO lacks voxcad-code-2014/Voxelyze" >&2; exit 2; }
OBJ=$(mktemp -d)
trap 'rm -rf "$OBJ"' EXIT
FILES="VX_Benchmark VX_Bond VX_Environment VX_FEA VX_FRegion VX_MeshUtil VX_Object VX_Sim
  VX_SimGA VX_Voxel VXS_BondCollision VXS_Bond VXS_BondInternal VXS_Voxel Utils/Array3D
  Utils/MarchCube Utils/Mesh Utils/XML_Rip Utils/tinyxml Utils/tinyxmlerror Utils/tinyxmlparser"
for f in $FILES; do
  g++ -O3 -std=c++11 -w -I"$SRC" -I"$SRC/Utils" -c "$SRC/$f.cpp" -o "$OBJ/$(basename "$f").o" &
  while [ "$(jobs -r | wc -l)" -ge 2 ]; do sleep 0.2; done
done
wait
g++ -O3 -std=c++11 -w -I"$SRC" -I"$SRC/Utils" -c "$MAIN" -o "$OBJ/main.o"
mkdir -p "$OUT"
g++ -O3 "$OBJ"/*.o -o "$OUT/voxelyze" -lm
echo "$OUT/voxelyze"
