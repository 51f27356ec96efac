"""Write a robot as a VXA file for the paper's VoxCad/Voxelyze.

The file carries the fields that the authors' writer emits (writeVoxelyzeFileOrig in
cppn/mainSoftbotTwoNetworks_phaesOffset.py of ncheney/morphological-innovation-protection),
with values taken from a :class:`SimConfig` and one robot, so any champion can be opened in
VoxCad or run by the paper-era command-line ``voxelyze -f FILE.vxa``.

Mapping (docs/voxelyze.md, "VXA export"):

    SimConfig / Robots              VXA
    dt_fraction                     Simulator/Integration/DtFrac
    internal/floor/global_damping   Damping/BondDampingZ, ColDampingZ, SlowDampingZ
    self_collision                  Collisions/SelfColEnabled (ColSystem 3, CollisionHorizon 2)
    settle_time + cycles/f          StopCondition (type 2, sim time) StopConditionValue
    settle_time                     StopCondition/InitCmTime (fitness measured from here)
    gravity (0, 0, gz), floor       Environment/Gravity GravEnabled, GravAcc, FloorEnabled
    amplitude, frequency            Thermal TempAmp = TempBase + amplitude / CTE (VX1 reads
                                    TempAmp as a temperature: its amplitude is TempAmp -
                                    TempBase), TempPeriod = 1/f
    voxel_size                      VXC/Lattice/Lattice_Dim
    youngs_modulus, hard_modulus,   Palette materials 1 Passive_Soft, 2 Passive_Hard,
    density, poisson_ratio, friction  3 Active_+ (CTE +0.01), 4 Active_-, 5 Aperture
    material 1 / 2 / 3              digit 1 / 3 / 2 (passive / muscle / hard)
    phase                           VXC/Structure/PhaseOffset, cycles
    synapses (controller neural)    VXC/Structure/numSynapses 16 and SynapseWeights (in
                                    place of PhaseOffset), for voxcad-code-2014_neuralNet
    fixed                           one fully fixed box region per fixed voxel

Layers: one ``<Layer>`` per z, cells in x-fastest then y order (index x + X*y); the
PhaseOffset layers list every cell the same way, comma separated; SynapseWeights layers
list every cell's 16 weights in turn (the simulator's indices), as the authors' writer
of cppn/mainSoftbotTwoNetworks_neuralNet.py does. Empty bottom layers are
dropped so that the lowest voxel starts on the floor, as in torchsoft.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from torchsoft.durable import write_atomically
from torchsoft.physics.config import SimConfig
from torchsoft.physics.robots import Robots

CTE_MUSCLE = 0.01  # the authors' Active_+ CTE; CTE (TempAmp - TempBase) = amplitude
TEMP_BASE = 25.0
DIGIT = {0: "0", 1: "1", 2: "3", 3: "2"}  # torchsoft material code -> VXA palette ID


def save_vxa(path: str | os.PathLike, robots: Robots, cfg: SimConfig | None = None, *,
             index: int | None = None, fitness_file: str = "softbotsOutput.xml") -> Path:
    """Write robot ``index`` of ``robots`` as a VXA file at ``path`` and return the path.

    Args:
        path: the .vxa file to write (atomically).
        robots: a batch; ``index`` may be omitted when it holds one robot.
        cfg: world and material settings; defaults to ``SimConfig()``.
        index: which robot of the batch to write.
        fitness_file: the fitness file name VoxCad's command-line voxelyze writes.
    """
    cfg = SimConfig() if cfg is None else cfg
    if not isinstance(robots, Robots):
        raise ValueError(f"robots: expected ts.Robots, got {type(robots).__name__}")
    i = _robot_index(robots, index)
    gz = _vertical_gravity(cfg)
    if cfg.dt is not None:
        raise ValueError("dt: a VXA file has no fixed time step (VoxCad uses DtFrac); "
                         "set dt=None and use dt_fraction")
    _expressible(cfg)
    if not fitness_file or any(c in fitness_file for c in "<>&\n"):
        raise ValueError(f"fitness_file: must be a plain non-empty file name, got {fitness_file!r}")
    material = robots.material[i].detach().cpu().numpy().astype(np.int64)  # [X, Y, Z]
    phase = robots.phase[i].detach().cpu().double().numpy()  # [X, Y, Z]
    fixed = None if robots.fixed is None else robots.fixed[i].detach().cpu().numpy()
    if not material.any():
        raise ValueError(f"robots: robot {i} has no voxels")
    k0 = int(np.nonzero(material.any(axis=(0, 1)))[0][0])  # lowest occupied layer
    material, phase = material[:, :, k0:], phase[:, :, k0:]
    fixed = None if fixed is None else fixed[:, :, k0:]
    synapses = (None if robots.synapses is None
                else robots.synapses[i, :, :, k0:].detach().cpu().double().numpy())
    frequency = float(robots.frequency[i])
    text = _document(cfg, material, phase, fixed, frequency, gz, fitness_file, synapses)
    return write_atomically(Path(path), lambda f: f.write(text.encode("iso-8859-1")))


def _expressible(cfg: SimConfig) -> None:
    """Refuse settings a VX1 file cannot say (rather than write a file of another task)."""
    if not cfg.world.flat:
        raise ValueError(f"world: a VXA file has only VoxCad's flat floor; this robot was "
                         f"evaluated on {cfg.world.describe()}, which VX1 cannot express "
                         "(export it with world='flat' to compare on the floor)")
    if cfg.friction not in ("preset", "vx1"):
        raise ValueError(f"friction: VoxCad has VX1's floor friction only, not "
                         f"{cfg.friction!r}")
    if cfg.fitness != "xy":
        raise ValueError(f"fitness: VoxCad's fitness file holds the planar distance ('xy'), "
                         f"not {cfg.fitness!r}")


def _robot_index(robots: Robots, index: int | None) -> int:
    b = robots.batch_size
    if index is None:
        if b != 1:
            raise ValueError(f"index: robots holds {b} robots; pass index= in 0..{b - 1}")
        return 0
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < b:
        raise ValueError(f"index: must be an int in 0..{b - 1}, got {index!r}")
    return index


def _vertical_gravity(cfg: SimConfig) -> float:
    gx, gy, gz = cfg.gravity
    if gx != 0 or gy != 0:
        raise ValueError(f"gravity: VoxCad's gravity is vertical only; got {cfg.gravity}, "
                         "allowed (0, 0, gz)")
    return gz


def temp_amp(amplitude: float) -> float:
    """The VXA TempAmp of a muscle size amplitude: VX1 (VX_Environment) sets its temperature
    amplitude to TempAmp - TempBase when the file has no TempAmplitude, so the paper's
    +-14% is TempAmp 39 at TempBase 25, as the authors' files say."""
    return TEMP_BASE + amplitude / CTE_MUSCLE


def _num(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "0"


def _document(cfg: SimConfig, material: np.ndarray, phase: np.ndarray,
              fixed: np.ndarray | None, frequency: float, gz: float, fitness_file: str,
              synapses: np.ndarray | None = None) -> str:
    nx, ny, nz = material.shape
    self_collision, poisson = cfg.self_collision, cfg.poisson_ratio
    duration = cfg.settle_time + cfg.cycles / frequency
    out = ['<?xml version="1.0" encoding="ISO-8859-1"?>', '<VXA Version="1.0">', "<Simulator>",
           _block("Integration", Integrator=0, DtFrac=_num(cfg.dt_fraction)),
           _block("Damping", BondDampingZ=_num(cfg.internal_damping),
                  ColDampingZ=_num(cfg.floor_damping), SlowDampingZ=_num(cfg.global_damping)),
           _block("Collisions", SelfColEnabled=int(self_collision), ColSystem=3,
                  CollisionHorizon=2),
           _block("Features", FluidDampEnabled=0, PoissonKickBackEnabled=0,
                  EnforceLatticeEnabled=0),
           "<SurfMesh>\n<CMesh>\n<DrawSmooth>1</DrawSmooth>\n<Vertices/>\n<Facets/>\n<Lines/>\n"
           "</CMesh>\n</SurfMesh>",
           _block("StopCondition", StopConditionType=2, StopConditionValue=_num(duration),
                  InitCmTime=_num(cfg.settle_time)),
           _block("GA", WriteFitnessFile=1, FitnessFileName=escape(fitness_file)),
           "</Simulator>", "<Environment>"]
    out += _fixed_regions(fixed)
    out += [_block("Gravity", GravEnabled=int(gz != 0), GravAcc=_num(gz),
                   FloorEnabled=int(cfg.floor), FloorSlope=_num(0.0)),
            _block("Thermal", TempEnabled=1, TempAmp=_num(temp_amp(cfg.amplitude)),
                   TempBase=_num(TEMP_BASE), VaryTempEnabled=1, TempPeriod=_num(1.0 / frequency)),
            "</Environment>", '<VXC Version="0.93">',
            _block("Lattice", Lattice_Dim=_num(cfg.voxel_size), X_Dim_Adj=1, Y_Dim_Adj=1,
                   Z_Dim_Adj=1, X_Line_Offset=0, Y_Line_Offset=0, X_Layer_Offset=0,
                   Y_Layer_Offset=0),
            _block("Voxel", Vox_Name="BOX", X_Squeeze=1, Y_Squeeze=1, Z_Squeeze=1),
            "<Palette>"]
    soft, hard = cfg.youngs_modulus, cfg.hard_modulus
    palette = [(1, "Passive_Soft", (0, 1, 1), soft, 0.0), (2, "Passive_Hard", (0, 0, 1), hard, 0.0),
               (3, "Active_+", (1, 0, 0), soft, CTE_MUSCLE),
               (4, "Active_-", (0, 1, 0), soft, -CTE_MUSCLE),
               (5, "Aperture", (1, 0.784, 0), 10 * soft, 0.0)]
    for mid, name, rgb, modulus, cte in palette:
        out.append(_material(cfg, mid, name, rgb, modulus, cte, poisson))
    out += ["</Palette>", '<Structure Compression="ASCII_READABLE">',
            f"<X_Voxels>{nx}</X_Voxels>", f"<Y_Voxels>{ny}</Y_Voxels>",
            f"<Z_Voxels>{nz}</Z_Voxels>"]
    if synapses is not None:
        out.append(f"<numSynapses>{synapses.shape[-1]}</numSynapses>")
    out.append("<Data>")
    for k in range(nz):  # x fastest, then y: the cell index is x + X*y
        digits = "".join(DIGIT[int(c)] for c in material[:, :, k].T.reshape(-1))
        out.append(f"<Layer><![CDATA[{digits}]]></Layer>")
    out.append("</Data>")
    if synapses is not None:
        out += _synapse_layers(synapses)
    else:
        out.append("<PhaseOffset>")
        for k in range(nz):
            values = "".join(f"{_num(v)}, " for v in phase[:, :, k].T.reshape(-1))
            out.append(f"<Layer><![CDATA[{values}]]></Layer>")
        out.append("</PhaseOffset>")
    out += ["</Structure>", "</VXC>", "</VXA>", ""]
    return "\n".join(out)


def _synapse_layers(synapses: np.ndarray) -> list[str]:
    """SynapseWeights: per z layer, every cell (x fastest, then y) with its weights."""
    out = ["<SynapseWeights>"]
    for k in range(synapses.shape[2]):
        cells = synapses[:, :, k].transpose(1, 0, 2).reshape(-1)  # [Y * X * 16]
        out.append(f"<Layer><![CDATA[{''.join(f'{_num(v)}, ' for v in cells)}]]></Layer>")
    out.append("</SynapseWeights>")
    return out


def _block(tag: str, **fields: object) -> str:
    inner = "\n".join(f"<{k}>{v}</{k}>" for k, v in fields.items())
    return f"<{tag}>\n{inner}\n</{tag}>"


def _material(cfg: SimConfig, mid: int, name: str, rgb: tuple[float, float, float],
              modulus: float, cte: float, poisson: float) -> str:
    display = _block("Display", Red=rgb[0], Green=rgb[1], Blue=rgb[2], Alpha=1)
    mech = _block("Mechanical", MatModel=0, Elastic_Mod=_num(modulus), Plastic_Mod=0,
                  Yield_Stress=0, FailModel=0, Fail_Stress=0, Fail_Strain=0,
                  Density=_num(cfg.density), Poissons_Ratio=_num(poisson), CTE=_num(cte),
                  uStatic=_num(cfg.static_friction), uDynamic=_num(cfg.kinetic_friction))
    head = f'<Material ID="{mid}">\n<MatType>0</MatType>\n<Name>{name}</Name>'
    return f"{head}\n{display}\n{mech}\n</Material>"


def _fixed_regions(fixed: np.ndarray | None) -> list[str]:
    """One fully fixed box (DofFixed 63) per fixed voxel, in workspace fractions."""
    cells = [] if fixed is None else np.argwhere(fixed)
    if len(cells) == 0:
        return ["<Fixed_Regions>\n<NumFixed>0</NumFixed>\n</Fixed_Regions>",
                "<Forced_Regions>\n<NumForced>0</NumForced>\n</Forced_Regions>"]
    shape = np.array(fixed.shape, dtype=np.float64)
    out = ["<Boundary_Conditions>", f"<NumBCs>{len(cells)}</NumBCs>"]
    for cell in cells:  # a box covering the voxel's middle half, so only its centre is inside
        lo, size = (cell + 0.25) / shape, 0.5 / shape
        out.append(_block(
            "FRegion", PrimType=0, X=_num(lo[0]), Y=_num(lo[1]), Z=_num(lo[2]),
            dX=_num(size[0]), dY=_num(size[1]), dZ=_num(size[2]), Radius=0, R=0.4, G=0.6, B=0.4,
            alpha=1, DofFixed=63, ForceX=0, ForceY=0, ForceZ=0, TorqueX=0, TorqueY=0, TorqueZ=0,
            DisplaceX=0, DisplaceY=0, DisplaceZ=0, AngDisplaceX=0, AngDisplaceY=0,
            AngDisplaceZ=0))
    out.append("</Boundary_Conditions>")
    return out
