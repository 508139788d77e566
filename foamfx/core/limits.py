"""What the machine can hold: memory estimates checked before a stage allocates.

``foamfx sim`` has its pre-flight (foamfx.solver.preflight). The stages after it
(the foam pass, the renderer, the importer) check theirs here, from sizes
known before anything big is allocated: projective nodes, image pixels,
particles in a frame. Each refuses in one line naming the key that sets the
size, what it needs and what the machine has available now. This module
imports nothing from the solver, so every stage may use it.

The byte counts are what the stage allocates per node, pixel or particle,
counted from its arrays (float64 maps, per-thread buffers, frame slots), with
a margin; they are bounds for a refusal, not a prediction of the peak.
"""

import os

from foamfx.core.errors import FoamfxError

#: What the warmed-up process holds before a stage allocates (numba, numpy, pxr).
BASE_BYTES = 200 << 20
#: Foam pass, per projective node: the depth, nearest-index and D maps of every thread group
#: (16 B each per group), Z, D, F, the curvature flow's buffers, the labels and the
#: emission weights (about 30 float64 maps).
BYTES_PER_NODE = 256
BYTES_PER_NODE_PER_THREAD = 16
#: Foam pass, per water particle of a frame: two frame slots of the water (id, 6 vectors,
#: scalars in float64) and the sampled fields.
BYTES_PER_WATER_PARTICLE = 2 * 200 + 100
#: Renderer, per pixel: the float32 image, the float64 tile buffers, the uint8 copy and
#: PIL's copies for the PNG, the key and the label.
BYTES_PER_PIXEL = 64
#: Importer, per point of a frame: the source frame, the previous one, the derived
#: vectors (float64) and the id-matching grid.
BYTES_PER_IMPORT_POINT = 1200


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


def gib(n):
    return f"{n / 2**30:.3g} GiB"


def check_memory(need, where, what, hint):
    """FoamfxError ``where: what needs N GiB ... ; hint`` when ``need`` bytes exceed what is available."""
    available, total = available_memory()
    if need > available:
        raise FoamfxError(f"{where}: {what} needs about {gib(need)} of memory, this machine has "
                          f"{gib(available)} available of {gib(total)}; {hint}")


def foam_memory(nodes, water_particles, threads):
    """Bytes a foam pass needs for ``nodes`` (nx, ny) and frames of ``water_particles``."""
    n = int(nodes[0]) * int(nodes[1])
    return BASE_BYTES + n * (BYTES_PER_NODE + BYTES_PER_NODE_PER_THREAD * max(1, int(threads))) \
        + int(water_particles) * BYTES_PER_WATER_PARTICLE


def render_memory(width, height, images=1):
    """Bytes one rendered frame of ``width`` x ``height`` (``images`` side by side) needs."""
    return BASE_BYTES + int(width) * int(height) * int(images) * BYTES_PER_PIXEL


def import_memory(points):
    """Bytes the importer needs for frames of ``points`` points."""
    return BASE_BYTES + int(points) * BYTES_PER_IMPORT_POINT
