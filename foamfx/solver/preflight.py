"""Pre-flight: what a simulation will need, checked before anything is allocated.

``foamfx sim`` and ``foamfx run`` call :func:`check` after the scene is
loaded and before the solver allocates its grids. It refuses, in one line:

* a scene with nothing to simulate (no ``[[fluids]]`` and no emitter active
  in the frame range);
* a run whose memory estimate exceeds the memory available now, or whose
  cache (frames plus checkpoints) exceeds the free space of the output file
  system, saying what was needed and what the machine has (``--force``
  runs it anyway).

It also returns warnings for dubious scenes: water that can move far more
cells per frame than ``solver.cfl * solver.max_substeps`` lets a frame cover
(every frame would run with capped substeps, e.g. ``fps = 1e-9``).

The per-cell and per-particle byte counts are measured, not guessed:
``python -m benchmarks preflight`` runs small simulations at two grid sizes
and two fill levels, each in its own process, and fits the peak resident
memory the run added to ``cells * a + particles * b`` (docs/solver.md,
"Memory and disk").
"""

import math
import os
import shutil
from pathlib import Path

import numpy as np

from foamfx.io.cache import WATER_ATTRIBUTES
from foamfx.core.errors import FoamfxError, SceneError
from foamfx.solver.water_checkpoint import KEEP
from foamfx.solver.state import Particles
from foamfx.core.constants import PARTICLES_PER_CELL

#: Peak resident bytes the solver adds per grid cell and per particle (angular
#: stage on, frames and checkpoints written), fitted by ``python -m benchmarks
#: preflight`` over 8 runs (40^3-72^3 cells, 19 k-1.2 M particles; two fits
#: gave 144 and 152 B per cell, 303 B per particle both times, residuals < 1 MiB).
BYTES_PER_CELL = 150
BYTES_PER_PARTICLE = 305
#: What the warmed-up process holds before the solver allocates (numba, numpy,
#: the kernels): 173 MiB in those runs.
BASE_BYTES = 180 << 20
#: A frame file holds at most the cache attributes' own bytes: an upper bound, since frames are
#: compressed (about 43 B lossless, 20 B quantized of these 72 on the dam break; docs/cache_format.md).
DISK_BYTES_PER_PARTICLE = sum(a.components * np.dtype(a.dtype).itemsize for a in WATER_ATTRIBUTES.values())
#: A checkpoint stores every particle array at the solver's precision, and the pressure.
CHECKPOINT_BYTES_PER_PARTICLE = sum(np.dtype(Particles.DTYPES[name]).itemsize * math.prod(trailing)
                                    for name, trailing in Particles.TRAILING.items())
CHECKPOINT_BYTES_PER_CELL = 8
#: foamfx.solver.water_checkpoint keeps KEEP of them, and writes the next before the oldest goes.
CHECKPOINTS_ON_DISK = KEEP + 1
#: Seeding: 2 x 2 x 2 particles per cell.
#: A scene is dubious when its water can cross this many times more cells per frame
#: than cfl * max_substeps allow (the speed is an upper bound: free fall over the
#: domain's diagonal plus the fastest source). A frame that merely needs a few more
#: substeps than allowed is the solver's own per-frame warning.
SPEED_WARNING_FACTOR = 10.0


class Estimate:
    """Cells, particles, memory (bytes) and disk (bytes) of one run."""

    def __init__(self, cells, particles, frames):
        self.cells = int(cells)
        self.particles = int(particles)
        self.frames = int(frames)
        self.memory = BASE_BYTES + self.cells * BYTES_PER_CELL + self.particles * BYTES_PER_PARTICLE
        self.checkpoint = self.particles * CHECKPOINT_BYTES_PER_PARTICLE + self.cells * CHECKPOINT_BYTES_PER_CELL
        self.disk = self.particles * self.frames * DISK_BYTES_PER_PARTICLE + CHECKPOINTS_ON_DISK * self.checkpoint


def grid_shape(domain):
    """(nx, ny, nz) of a ``[domain]`` (foamfx.solver.flip.make_grid's rule), without allocating."""
    dx = max(domain.size[:2] if domain.dim == 2 else domain.size) / domain.resolution
    shape = [max(1, int(round(s / dx))) for s in domain.size]
    if domain.dim == 2:
        shape[2] = 1
    return tuple(shape), dx


def _shape_volume(shape, dx, planar, scene=None, key="volume"):
    """Volume (m^3) a scene shape holds; in a 2D run its cross-section times one cell.

    A USD mesh (``scene`` resolves its file) counts its enclosed volume, in 2D
    divided by its depth in z and times one cell.
    """
    kind = shape.shape
    if kind == "usd":
        from foamfx.world.usd_solids import usd_mesh_volume

        volume, depth = usd_mesh_volume(shape, scene, key)
        return volume / max(depth, dx) * dx if planar else volume
    if kind == "box":
        sx, sy, sz = shape.size
        return sx * sy * (dx if planar else sz)
    if kind == "sphere":
        r = shape.radius
        return math.pi * r * r * dx if planar else 4.0 / 3.0 * math.pi * r ** 3
    r, h = shape.radius, shape.height  # cylinder
    return 2.0 * r * h * dx if planar else math.pi * r * r * h


def estimate(scene, frames_left=None):
    """An :class:`Estimate` of ``scene`` (a LoadedScene); ``frames_left``: frames still to write."""
    m = scene.model
    shape, dx = grid_shape(m.domain)
    planar = m.domain.dim == 2
    cells = shape[0] * shape[1] * shape[2]
    cell_volume = dx ** 3
    capacity = PARTICLES_PER_CELL * cells
    water = sum(min(_shape_volume(f.volume, dx, planar), cells * cell_volume) for f in m.fluids)
    first, last = m.scene.frames
    for i, e in enumerate(m.emitters):
        a, b = max(first, e.frames[0]), min(last, e.frames[1])
        if b < a:
            continue
        volume = _shape_volume(e.volume, dx, planar, scene, f"emitters.{i}.volume")
        speed = math.sqrt(sum(v * v for v in e.velocity))
        water += volume + speed * volume ** (2.0 / 3.0) * (b - a + 1) / m.scene.fps
    particles = min(water / cell_volume * PARTICLES_PER_CELL, capacity)
    frames = last - first + 1 if frames_left is None else frames_left
    return Estimate(cells, particles, frames)


def available_memory():
    """Bytes of memory available to a new allocation now (MemAvailable), and the total."""
    page = os.sysconf("SC_PAGE_SIZE")
    total = os.sysconf("SC_PHYS_PAGES") * page
    available = os.sysconf("SC_AVPHYS_PAGES") * page  # free pages only: a fallback
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    available = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    return available, total


def free_disk(path):
    """Free bytes on the file system that will hold ``path`` (its nearest existing ancestor)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return shutil.disk_usage(p).free


def _gib(n):
    return f"{n / 2**30:.3g} GiB"


def check_sources(scene):
    """SceneError if the scene has no water at its first frame and no emitter active in its frames."""
    m = scene.model
    first, last = m.scene.frames
    if m.fluids or any(e.frames[0] <= last and e.frames[1] >= first for e in m.emitters):
        return
    what = "no emitter is active in scene.frames" if m.emitters else "no [[emitters]]"
    raise SceneError(f"{scene.label}: fluids: the scene has no [[fluids]] and {what} "
                     f"{list(m.scene.frames)}: there is no water to simulate")


def speed_warnings(scene):
    """Warning lines for water that can outrun the substeps a frame may take."""
    m = scene.model
    shape, dx = grid_shape(m.domain)
    size = [n * dx for n in shape]
    g = [float(x) for x in m.solver.gravity]
    for force in m.forces:
        if force.type == "uniform":
            g = [a + b for a, b in zip(g, force.acceleration)]
    accel = math.sqrt(sum(a * a for a in g)) + sum(
        abs(f.tangential) + abs(f.inward) + abs(f.updraft) for f in m.forces if f.type == "tornado")
    # energy bound: what the accelerations can give over the domain's diagonal, plus the fastest source
    speed = math.sqrt(2.0 * accel * math.sqrt(sum(s * s for s in size)))
    sources = [math.sqrt(sum(v * v for v in f.velocity)) for f in m.fluids]
    sources += [math.sqrt(sum(v * v for v in e.velocity)) for e in m.emitters]
    speed += max(sources, default=0.0)
    cells_per_frame = speed / (m.scene.fps * dx)
    reach = m.solver.cfl * m.solver.max_substeps
    if cells_per_frame > SPEED_WARNING_FACTOR * reach:
        return [f"{scene.label}: scene.fps: water may reach {speed:.3g} m/s, {cells_per_frame:.3g} cells a "
                f"frame at {m.scene.fps:g} frames/s, far beyond solver.cfl x solver.max_substeps = "
                f"{reach:g} cells: every frame will run with capped substeps (raise scene.fps or "
                "solver.max_substeps)"]
    return []


def check(scene, out, frames_left=None, force=False):
    """Refuse (FoamfxError) a run that cannot fit; returns the scene's warning lines.

    ``out``: the shot folder (the cache goes to ``out/water``); ``frames_left``:
    frames still to write (None: all of the scene's); ``force``: skip the
    memory and disk checks (``--no-preflight``; the scene checks still apply).
    """
    check_sources(scene)
    warnings = speed_warnings(scene)
    if force:
        return warnings
    need = estimate(scene, frames_left)
    available, total = available_memory()
    if need.memory > available:
        raise FoamfxError(
            f"{scene.label}: domain.resolution: the run needs about {_gib(need.memory)} of memory "
            f"({need.cells:,} cells x {BYTES_PER_CELL} B + {need.particles:,} particles x "
            f"{BYTES_PER_PARTICLE} B), this machine has {_gib(available)} available of {_gib(total)}; "
            "lower domain.resolution or use --no-preflight")
    free = free_disk(out)
    if need.disk > free:
        raise FoamfxError(
            f"{scene.label}: scene.frames: the cache needs about {_gib(need.disk)} of disk "
            f"({need.frames} frames x {need.particles:,} particles x {DISK_BYTES_PER_PARTICLE} B + "
            f"{CHECKPOINTS_ON_DISK} checkpoints x {_gib(need.checkpoint)}), {Path(out)} has {_gib(free)} free; "
            "free some space, simulate fewer frames or use --no-preflight")
    return warnings
