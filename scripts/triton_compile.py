#!/usr/bin/env python
"""Compile the Triton kernel for a CUDA GPU without one, and report its resources.

    python scripts/triton_compile.py [--arch 90] [--cases 5:float32,10:float32,5:float64]

Prints JSON: per case, compile seconds and, from the ptxas that ships with triton, the
registers per thread and the bytes spilled to local memory (spills cost speed).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if os.environ.get("TRITON_INTERPRET") == "1":
    sys.exit("triton_compile.py: unset TRITON_INTERPRET (the interpreter cannot compile)")
if importlib.util.find_spec("triton") is None:
    sys.exit("triton_compile.py: triton is not installed (pip install -e '.[gpu]')")

import torch  # noqa: E402

from torchsoft.physics.lattice.triton_step import BLOCK, WARPS, compile_for  # noqa: E402

DTYPES = {"float32": torch.float32, "float64": torch.float64}


def resources(ptx: str, arch: int) -> dict:
    from triton.backends.nvidia.compiler import get_ptxas

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "kernel.ptx"
        src.write_text(ptx)
        suffix = "a" if arch >= 90 else ""
        out = subprocess.run([get_ptxas(arch).path, f"-arch=sm_{arch}{suffix}", "-v", str(src),
                              "-o", str(Path(tmp) / "kernel.cubin")],
                             capture_output=True, text=True, check=True).stderr
    regs = re.search(r"Used (\d+) registers", out)
    spills = re.search(r"(\d+) bytes spill stores, (\d+) bytes spill loads", out)
    return {"registers": int(regs.group(1)) if regs else None,
            "spill_stores_bytes": int(spills.group(1)) if spills else 0,
            "spill_loads_bytes": int(spills.group(2)) if spills else 0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--arch", type=int, default=90, help="compute capability, 90 = H100")
    ap.add_argument("--cases", default="5:float32,10:float32,5:float64",
                    help="comma-separated RESOLUTION:DTYPE")
    ap.add_argument("--block", type=int, default=BLOCK)
    ap.add_argument("--warps", type=int, default=WARPS)
    args = ap.parse_args()
    report = []
    for case in args.cases.split(","):
        r, dtype = case.split(":")
        t0 = time.perf_counter()
        kernel = compile_for((int(r),) * 3, DTYPES[dtype], arch=args.arch, block=args.block,
                             warps=args.warps)
        entry = {"R": int(r), "dtype": dtype, "arch": args.arch, "block": args.block,
                 "warps": args.warps, "compile_s": round(time.perf_counter() - t0, 2)}
        entry.update(resources(kernel.asm["ptx"], args.arch))
        report.append(entry)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
