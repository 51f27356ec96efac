#!/usr/bin/env bash
# Build the paper-era command-line voxelyze (reads a VXA file, writes a fitness XML) from a
# checkout (or a bare git mirror) of ncheney/morphological-innovation-protection, outside
# this repository.
#   scripts/voxelyze/build_vx1.sh [--neural] /path/to/morphological-innovation-protection [OUT_DIR]
# Writes OUT_DIR/voxelyze (default: /tmp/torchsoft-voxelyze, with --neural
# /tmp/torchsoft-voxelyze-neural). Run: voxelyze -f FILE.vxa
# --neural builds the closed-loop-controller variant, voxcad-code-2014_neuralNet (the paper's
# side note; it reads the SynapseWeights that ts.save_vxa writes for controller=neural).
set -euo pipefail
TREE=voxcad-code-2014
DEFAULT_OUT=/tmp/torchsoft-voxelyze
if [ "${1:-}" = "--neural" ]; then
  TREE=voxcad-code-2014_neuralNet
  DEFAULT_OUT=/tmp/torchsoft-voxelyze-neural
  shift
fi
REPO=${1:?usage: build_vx1.sh [--neural] MIP_CHECKOUT [OUT_DIR]}
OUT=${2:-$DEFAULT_OUT}
OBJ=$(mktemp -d)
trap 'rm -rf "$OBJ"' EXIT
# A bare git directory (a mirror, e.g. .../morphological-innovation-protection.git) works
# too: only the two source folders are taken from it (its release/ binaries are not needed).
if [ ! -d "$REPO/$TREE" ] && git --git-dir="$REPO" rev-parse -q --verify HEAD >/dev/null 2>&1; then
  mkdir "$OBJ/src"
  # (a mirror may lack blobs outside these folders, which git archive reports and skips)
  git --git-dir="$REPO" archive HEAD "$TREE/Voxelyze" "$TREE/voxelyzeMain" 2>/dev/null \
    | tar -x -C "$OBJ/src" || true
  REPO="$OBJ/src"
fi
SRC="$REPO/$TREE/Voxelyze"
MAIN="$REPO/$TREE/voxelyzeMain/main.cpp"
[ -f "$SRC/VX_Sim.cpp" ] && [ -f "$MAIN" ] || { echo "error: $REPO lacks $TREE/Voxelyze" >&2; exit 2; }
command -v g++ >/dev/null || { echo "error: build_vx1.sh needs g++ (apt install g++)" >&2; exit 2; }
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
