"""The fused GPU kernel (Triton): the same physics as step.py, many steps per launch.

One program owns G whole robots (G = 1 at R=5), so the nodes of a step only ever wait
for each other inside the program (a block barrier), never across the grid, and one
launch advances the state by hundreds of steps. Each step, the program sweeps its
nodes in chunks of BLOCK lanes, one node per lane, reading the current state from one
half of a double-buffered copy and writing the next into the other half; with the
voxels' actuated k * s written first, that is two barriers per step.

Each node gathers the forces of its 26 springs itself: for direction d it computes the
spring (n, n+d) and, again, the spring (n-d, n) with the same operands in the same
order as the node n-d does, so both ends see the bit-identical force. That doubles the
spring arithmetic but needs no scatter and no atomics, so results do not depend on
thread timing: a robot's result is deterministic and independent of the batch.

Layout inside the kernel is robot-major ([B, 3, N] state, [B, C] padded cells, [B, N]
node fields): the threads of a program sweep a robot's nodes, so loads coalesce. The
13 directions are loops, not unrolled: unrolled, the compiler hoists the loads of all
26 springs and spills registers (``scripts/triton_compile.py`` reports the registers).

On a CUDA device this compiles with Triton. Under ``TRITON_INTERPRET=1`` (set before
triton is imported) the same kernel runs on CPU tensors in Triton's interpreter: far
too slow for work, but it is how the tests check the kernel on machines without a GPU.
"""

from __future__ import annotations

import os

import torch
import torch.nn.functional as F
import triton
import triton.language as tl

from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice.lattice import DIRECTIONS, Lattice, pad_cells

SQRT2 = tl.constexpr(1.4142135623730951)
SQRT3 = tl.constexpr(1.7320508075688772)
# Launch shape, chosen from the compiled kernel's register use (no GPU has run it yet):
# 256 lanes, one per thread, take 120 registers on sm_90 without spilling, so two
# programs fit an SM's register file. TORCHSOFT_TRITON_BLOCK and _WARPS override them
# for tuning (scripts/gpu_check.sh sweeps a few).
BLOCK = int(os.environ.get("TORCHSOFT_TRITON_BLOCK", "256"))
WARPS = int(os.environ.get("TORCHSOFT_TRITON_WARPS", "8"))


@triton.jit
def _sqrt(x):
    """Correctly rounded square root (tl.sqrt is the fast approximate one in float32)."""
    if x.dtype == tl.float32:
        return tl.sqrt_rn(x)
    else:
        return tl.sqrt(x)  # float64 square roots are IEEE on CUDA


@triton.jit
def _spring(xa, ya, za, ua, va, wa, xb, yb, zb, ub, vb, wb, k, c, ks, rest, tiny):
    """Force on node a of the spring and dashpot a -> b (the negative acts on b)."""
    dx = xb - xa
    dy = yb - ya
    dz = zb - za
    du = ub - ua
    dv = vb - va
    dw = wb - wa
    len2 = tl.maximum((dx * dx + dy * dy) + dz * dz, tiny)
    inv = 1.0 / _sqrt(len2)
    rate = ((dx * du + dy * dv) + dz * dw) * inv  # extension rate along the spring
    coef = k - (rest * ks - c * rate) * inv  # k (|dx| - rest) / |dx| + c rate / |dx|
    return coef * dx, coef * dy, coef * dz


@triton.jit
def _spring_cells(ck, cc, ks, base, live, zero, table, q, NCELL: tl.constexpr):
    """Summed k, c and k*s of the NCELL voxels sharing the spring of direction q that
    starts at the node whose padded cell index is ``base``."""
    k = zero
    c = zero
    s = zero
    for u in tl.static_range(NCELL):
        at = base + tl.load(table + 4 * q + u)
        k += tl.load(ck + at, mask=live, other=0.0)
        c += tl.load(cc + at, mask=live, other=0.0)
        s += tl.load(ks + at, mask=live, other=0.0)
    return k, c, s


@triton.jit
def _directions(fx, fy, fz, x0, x1, x2, v0, v1, v2, xs, vs, ck, cc, ks, node, cell,
                i, j, k, live, zero, rest, tiny, dirs, table, FIRST: tl.constexpr,
                LAST: tl.constexpr, NCELL: tl.constexpr,
                NX: tl.constexpr, NY: tl.constexpr, NZ: tl.constexpr):
    """For directions FIRST..LAST-1 (which share NCELL and the rest length): add the
    forces of the springs (n, n+d) and subtract those of (n-d, n)."""
    N: tl.constexpr = NX * NY * NZ
    CY: tl.constexpr = NY + 1
    CZ: tl.constexpr = NZ + 1
    for q in range(FIRST, LAST):
        di = tl.load(dirs + 3 * q)
        dj = tl.load(dirs + 3 * q + 1)
        dk = tl.load(dirs + 3 * q + 2)
        off = (di * NY + dj) * NZ + dk  # node offset of d
        coff = (di * CY + dj) * CZ + dk  # padded cell offset of d
        ahead = (live & (i + di >= 0) & (i + di < NX) & (j + dj >= 0) & (j + dj < NY)
                 & (k + dk >= 0) & (k + dk < NZ))
        behind = (live & (i - di >= 0) & (i - di < NX) & (j - dj >= 0) & (j - dj < NY)
                  & (k - dk >= 0) & (k - dk < NZ))

        b = node + off
        kk, cd, sd = _spring_cells(ck, cc, ks, cell, ahead, zero, table, q, NCELL)
        gx, gy, gz = _spring(x0, x1, x2, v0, v1, v2,
                             tl.load(xs + b, mask=ahead, other=0.0),
                             tl.load(xs + b + N, mask=ahead, other=0.0),
                             tl.load(xs + b + 2 * N, mask=ahead, other=0.0),
                             tl.load(vs + b, mask=ahead, other=0.0),
                             tl.load(vs + b + N, mask=ahead, other=0.0),
                             tl.load(vs + b + 2 * N, mask=ahead, other=0.0),
                             kk, cd, sd, rest, tiny)
        fx += gx
        fy += gy
        fz += gz

        a = node - off
        kk, cd, sd = _spring_cells(ck, cc, ks, cell - coff, behind, zero, table, q, NCELL)
        gx, gy, gz = _spring(tl.load(xs + a, mask=behind, other=0.0),
                             tl.load(xs + a + N, mask=behind, other=0.0),
                             tl.load(xs + a + 2 * N, mask=behind, other=0.0),
                             tl.load(vs + a, mask=behind, other=0.0),
                             tl.load(vs + a + N, mask=behind, other=0.0),
                             tl.load(vs + a + 2 * N, mask=behind, other=0.0),
                             x0, x1, x2, v0, v1, v2, kk, cd, sd, rest, tiny)
        fx -= gx
        fy -= gy
        fz -= gz
    return fx, fy, fz


@triton.jit
def _voxel_ks(ks_out, ck, amp, sin_phase, cos_phase, dt64, freq, settle, step, pid, B,
              dtype: tl.constexpr, G: tl.constexpr, C: tl.constexpr, BLOCK: tl.constexpr):
    """Every voxel's k * s(t) (the k-weighted rest-length numerator) at this step."""
    for chunk in range(0, (G * C + BLOCK - 1) // BLOCK):
        e = chunk * BLOCK + tl.arange(0, BLOCK)
        b = pid * G + e // C
        live = (e < G * C) & (b < B)
        at = b * C + e % C
        t = step * tl.load(dt64 + b, mask=live, other=0.0)  # float64
        cyc = tl.load(freq + b, mask=live, other=0.0) * t
        angle = (6.283185307179586 * (cyc - tl.floor(cyc))).to(dtype)
        act = tl.where(t >= settle - 1e-12, 1.0, 0.0).to(dtype)
        wave = (tl.load(sin_phase + at, mask=live, other=0.0) * tl.cos(angle)
                + tl.load(cos_phase + at, mask=live, other=0.0) * tl.sin(angle))
        scale = 1.0 + tl.load(amp + at, mask=live, other=0.0) * act * wave
        tl.store(ks_out + at, tl.load(ck + at, mask=live, other=0.0) * scale, mask=live)


@triton.jit(do_not_specialize=["B", "k0"])
def _steps(xs, vs, ks, ck, cc, amp, sin_phase, cos_phase,
           inv_mass, movable, global_c, contact_k, contact_c,
           dt64, freq, end_steps, frozen, program_steps, scalars, dirs, table, B, k0,
           NX: tl.constexpr, NY: tl.constexpr, NZ: tl.constexpr, G: tl.constexpr,
           BLOCK: tl.constexpr, FLOOR: tl.constexpr):
    """Advance robots [pid*G, pid*G + G) by program_steps[pid] steps from step k0.

    The program's G*N nodes are swept in chunks of BLOCK lanes, one lane per node.
    xs, vs: [2, B, 3, N] state (buffer 0 in and out, buffer 1 scratch); ks: [2, B, C]
    scratch for the voxels' k * s; scalars: float64 [settle, L, gx, gy, gz, mu_s, mu_d]
    (Triton would pass Python floats as float32); dirs: int32 [13, 3] the lattice
    directions; table: int32 [13, 4] the padded-cell offsets, from a spring's first
    node, of the voxels that share it; the rest as in native_step.cpp.
    """
    N: tl.constexpr = NX * NY * NZ
    CY: tl.constexpr = NY + 1
    CZ: tl.constexpr = NZ + 1
    C: tl.constexpr = (NX + 1) * CY * CZ
    dtype = xs.dtype.element_ty
    pid = tl.program_id(0)
    steps = tl.load(program_steps + pid)
    settle = tl.load(scalars)
    L = tl.load(scalars + 1).to(dtype)
    gx = tl.load(scalars + 2).to(dtype)
    gy = tl.load(scalars + 3).to(dtype)
    gz = tl.load(scalars + 4).to(dtype)
    mu_s = tl.load(scalars + 5).to(dtype)
    mu_d = tl.load(scalars + 6).to(dtype)
    tiny = 1e-12 * L * L
    state = B * 3 * N  # buffer strides
    cells = B * C

    for s in range(0, steps):
        step = k0 + s
        src = s % 2
        xr = xs + src * state
        vr = vs + src * state
        kr = ks + src * cells
        _voxel_ks(kr, ck, amp, sin_phase, cos_phase, dt64, freq, settle, step, pid, B,
                  dtype, G, C, BLOCK)
        tl.debug_barrier()

        for chunk in range(0, (G * N + BLOCK - 1) // BLOCK):
            e = chunk * BLOCK + tl.arange(0, BLOCK)
            b = pid * G + e // N
            n = e % N
            live = (e < G * N) & (b < B)
            i = n // (NY * NZ)
            j = (n // NZ) % NY
            k = n % NZ
            node = b * (3 * N) + n  # component q at node + q * N
            field = b * N + n
            cell = b * C + (i * CY + j) * CZ + k  # padded cell (i, j, k) = voxel (i-1, j-1, k-1)
            x0 = tl.load(xr + node, mask=live, other=0.0)
            x1 = tl.load(xr + node + N, mask=live, other=0.0)
            x2 = tl.load(xr + node + 2 * N, mask=live, other=0.0)
            v0 = tl.load(vr + node, mask=live, other=0.0)
            v1 = tl.load(vr + node + N, mask=live, other=0.0)
            v2 = tl.load(vr + node + 2 * N, mask=live, other=0.0)
            zero = tl.zeros_like(x0)

            # Edges (4 voxels share one), face diagonals (2) and body diagonals (1).
            fx, fy, fz = _directions(zero, zero, zero, x0, x1, x2, v0, v1, v2, xr, vr, ck, cc,
                                     kr, node, cell, i, j, k, live, zero, L, tiny, dirs, table,
                                     0, 3, 4, NX, NY, NZ)
            fx, fy, fz = _directions(fx, fy, fz, x0, x1, x2, v0, v1, v2, xr, vr, ck, cc, kr,
                                     node, cell, i, j, k, live, zero, L * SQRT2, tiny, dirs,
                                     table, 3, 9, 2, NX, NY, NZ)
            fx, fy, fz = _directions(fx, fy, fz, x0, x1, x2, v0, v1, v2, xr, vr, ck, cc, kr,
                                     node, cell, i, j, k, live, zero, L * SQRT3, tiny, dirs,
                                     table, 9, 13, 1, NX, NY, NZ)

            # Nodes: global damping, floor, gravity, symplectic Euler, Coulomb friction.
            im = tl.load(inv_mass + field, mask=live, other=0.0)
            mv = tl.load(movable + field, mask=live, other=0.0)
            gc = tl.load(global_c + field, mask=live, other=0.0)
            running = (step < tl.load(end_steps + b, mask=live, other=0)) & (
                tl.load(frozen + b, mask=live, other=1) == 0)
            h = tl.where(running, tl.load(dt64 + b, mask=live, other=0.0), 0.0).to(dtype)
            fx = fx - gc * v0
            fy = fy - gc * v1
            fz = fz - gc * v2
            if FLOOR:
                kc = tl.load(contact_k + field, mask=live, other=0.0)
                fc = tl.load(contact_c + field, mask=live, other=0.0)
                depth = tl.maximum(-x2, 0.0)
                normal = tl.where(depth > 0.0, tl.maximum(kc * depth - fc * v2, 0.0), 0.0)
                fz = fz + normal
            v0 = v0 + h * (fx * im + gx * mv)
            v1 = v1 + h * (fy * im + gy * mv)
            v2 = v2 + h * (fz * im + gz * mv)
            if FLOOR:
                touching = (x2 + h * v2 <= 0.0) & (im > 0.0)
                impulse = tl.where(touching, tl.maximum(normal * h * im, tl.maximum(-v2, 0.0)),
                                   0.0)
                speed = _sqrt(v0 * v0 + v1 * v1)
                keep = tl.where(speed <= mu_s * impulse, 0.0,
                                1.0 - mu_d * impulse / tl.maximum(speed, 1e-30))
                v0 = v0 * keep
                v1 = v1 * keep
            dst = (1 - src) * state
            tl.store(xs + dst + node, x0 + h * v0, mask=live)
            tl.store(xs + dst + node + N, x1 + h * v1, mask=live)
            tl.store(xs + dst + node + 2 * N, x2 + h * v2, mask=live)
            tl.store(vs + dst + node, v0, mask=live)
            tl.store(vs + dst + node + N, v1, mask=live)
            tl.store(vs + dst + node + 2 * N, v2, mask=live)
        tl.debug_barrier()

    if steps % 2 == 1:  # the state ended in buffer 1: bring it back to buffer 0
        for chunk in range(0, (3 * G * N + BLOCK - 1) // BLOCK):
            e = chunk * BLOCK + tl.arange(0, BLOCK)
            live = (e < 3 * G * N) & (pid * G + e // (3 * N) < B)
            at = pid * G * 3 * N + e
            tl.store(xs + at, tl.load(xs + state + at, mask=live), mask=live)
            tl.store(vs + at, tl.load(vs + state + at, mask=live), mask=live)


def robots_per_program(grid: tuple[int, int, int], block: int) -> int:
    """G: as many whole robots as fit a program's ``block`` lanes, at least one."""
    X, Y, Z = grid
    return max(1, block // ((X + 1) * (Y + 1) * (Z + 1)))


def direction_tables(grid: tuple[int, int, int], device) -> tuple[torch.Tensor, torch.Tensor]:
    """int32 [13, 3] directions and [13, 4] padded-cell offsets of each direction's
    voxels, relative to the padded cell (i, j, k) of the spring's first node (i, j, k):
    along an axis where the spring does not move, the cells either side of the node;
    where it moves by +1 the cell ahead; by -1 the cell behind. Unused slots are 0."""
    _, Y, Z = grid
    cy, cz = Y + 2, Z + 2
    per_axis = {1: (1,), -1: (0,), 0: (0, 1)}
    table = []
    for d in DIRECTIONS:
        offsets = [(a * cy + b) * cz + c for a in per_axis[d[0]] for b in per_axis[d[1]]
                   for c in per_axis[d[2]]]
        table.append(offsets + [0] * (4 - len(offsets)))
    as_int = dict(dtype=torch.int32, device=device)
    return torch.tensor(DIRECTIONS, **as_int), torch.tensor(table, **as_int)


class TritonStepper:
    """Advances a chunk's state in place, many steps per launch.

    Args:
        block: lanes (nodes) a program sweeps at once, a power of 2; a program holds
            max(1, block // N) robots of N nodes.
        warps: warps per program (block / 32 gives one lane per thread).
    """

    def __init__(self, lat: Lattice, cfg: SimConfig, block: int = BLOCK, warps: int = WARPS):
        if block < 16 or block & (block - 1):
            raise ValueError(f"block (TORCHSOFT_TRITON_BLOCK): must be a power of 2 >= 16, "
                             f"got {block!r}")
        if warps not in (1, 2, 4, 8, 16, 32):
            raise ValueError(f"warps (TORCHSOFT_TRITON_WARPS): must be one of 1, 2, 4, 8, 16, "
                             f"32, got {warps!r}")
        X, Y, Z = lat.grid
        B = lat.batch_size
        N = (X + 1) * (Y + 1) * (Z + 1)
        C = (X + 2) * (Y + 2) * (Z + 2)
        self._block, self._warps = block, warps
        self._g = robots_per_program(lat.grid, block)
        self._programs = -(-B // self._g)
        self._shape = (3, X + 1, Y + 1, Z + 1, B)

        def nodes(field: torch.Tensor) -> torch.Tensor:  # [NX, NY, NZ, B] -> [B, N]
            return field.reshape(N, B).T.contiguous()

        def cells(field: torch.Tensor) -> torch.Tensor:  # [X, Y, Z, B] -> padded [B, C]
            return pad_cells(field).reshape(C, B).T.contiguous()

        dtype, dev = lat.rest_x.dtype, lat.rest_x.device
        self._xs = torch.zeros(2, B, 3, N, dtype=dtype, device=dev)
        self._vs = torch.zeros_like(self._xs)
        self._ks = torch.zeros(2, B, C, dtype=dtype, device=dev)
        self._fields = [cells(lat.cell_k), cells(lat.cell_c), cells(lat.actuation),
                        cells(lat.sin_phase), cells(lat.cos_phase),
                        nodes(lat.inv_mass), nodes(lat.movable), nodes(lat.global_c),
                        nodes(lat.contact_k), nodes(lat.contact_c)]
        self._dt64 = lat.dt.double().contiguous()
        self._freq = lat.frequency.double().contiguous()
        self._end = lat.end_steps.long().contiguous()
        # A program stops at its longest robot (callers sort robots by duration).
        padded_end = F.pad(self._end, (0, self._programs * self._g - B))
        self._program_end = padded_end.view(self._programs, self._g).amax(1)
        gx, gy, gz = cfg.gravity
        self._scalars = torch.tensor([cfg.settle_time, cfg.voxel_size, gx, gy, gz,
                                      cfg.static_friction, cfg.kinetic_friction],
                                     dtype=torch.float64, device=dev)
        self._dirs, self._table = direction_tables(lat.grid, dev)
        self._floor = bool(cfg.floor)

    def advance(self, x: torch.Tensor, v: torch.Tensor, frozen: torch.Tensor, k0: int,
                n: int) -> None:
        """Step x and v ([3, NX, NY, NZ, B]) in place from step k0 by n steps."""
        if n <= 0:
            return
        _, NX, NY, NZ, B = self._shape
        self._xs[0].copy_(x.reshape(3, -1, B).permute(2, 0, 1))
        self._vs[0].copy_(v.reshape(3, -1, B).permute(2, 0, 1))
        steps = (self._program_end - k0).clamp(0, n).to(torch.int32)  # no host sync
        _steps[(self._programs,)](
            self._xs, self._vs, self._ks, *self._fields,
            self._dt64, self._freq, self._end, frozen.to(torch.int8), steps, self._scalars,
            self._dirs, self._table, B, k0,
            NX=NX, NY=NY, NZ=NZ, G=self._g, BLOCK=self._block, FLOOR=self._floor,
            num_warps=self._warps, enable_fp_fusion=False,
        )
        x.copy_(self._xs[0].permute(1, 2, 0).reshape(x.shape))
        v.copy_(self._vs[0].permute(1, 2, 0).reshape(v.shape))


def compile_for(grid: tuple[int, int, int], dtype: torch.dtype = torch.float32, *,
                floor: bool = True, arch: int = 90, block: int = BLOCK, warps: int = WARPS):
    """Compile the kernel ahead of time for CUDA compute capability ``arch``.

    Needs no GPU (Triton brings its own ptxas), so machines without one can still check
    that the kernel compiles and how many registers it takes. Not under the interpreter.
    """
    from triton.backends.compiler import GPUTarget
    from triton.compiler.compiler import ASTSource

    X, Y, Z = grid
    real = {torch.float32: "*fp32", torch.float64: "*fp64"}[dtype]
    pointers = {"dt64": "*fp64", "freq": "*fp64", "end_steps": "*i64", "frozen": "*i8",
                "program_steps": "*i32", "scalars": "*fp64", "dirs": "*i32", "table": "*i32"}
    constants = dict(NX=X + 1, NY=Y + 1, NZ=Z + 1, G=robots_per_program(grid, block),
                     BLOCK=block, FLOOR=floor)
    names = _steps.arg_names
    signature = {}
    for name in names:
        if name in constants:
            signature[name] = "constexpr"
        elif name in ("B", "k0"):
            signature[name] = "i32"
        else:
            signature[name] = pointers.get(name, real)
    source = ASTSource(fn=_steps, signature=signature,
                       constexprs={(names.index(k),): v for k, v in constants.items()})
    return triton.compile(source, target=GPUTarget("cuda", arch, 32),
                          options={"num_warps": warps, "enable_fp_fusion": False})
