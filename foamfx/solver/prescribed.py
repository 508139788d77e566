"""Prescribed water: a water cache written from a formula instead of the FLIP solver.

A scene with a ``[prescribed]`` section (:class:`foamfx.scene.model.PrescribedSection`)
makes ``foamfx sim`` write ``OUT/water`` from analytic motion: the same
attributes, manifest and atomic frame files as a simulated cache, so the foam
pass, the exporters and the renderer run on it unchanged. ``kind = "wave"``
is the paper's Eq. (17) (§5.1, Fig. 9), the motion of
:mod:`foamfx.experiments.fig9`, which takes its water from :func:`wave_motion`.

Per frame f at t = (f - first) / fps: positions and velocities from the
formula, ids 0..n-1 (persistent: particle i keeps its id), omega_z drawn
once and held, L = I omega with the ``[angular]`` inertia, and the frame
acceleration ``(v(t) - v(t - 1/fps)) * fps`` exactly as the solver defines it
(0 at the first frame). Resuming skips the frames already on disk; a cache of
other settings is refused as ``foamfx sim`` refuses it.
"""

import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from tqdm import tqdm

from foamfx.io import cache as cache_io
from foamfx.core.errors import CacheError, SceneError
from foamfx.io.failures import FailureLog
from foamfx.core.constants import PARTICLES_PER_CELL


def wave_motion(x0, t, speed, amplitude, wavelength, frequency, rest_y=0.0):
    """Eq. (17) at time t: positions (n, 2) and velocities (n, 2) of particles starting at ``x0`` (n,) m.

    x = x0 + speed t, y = rest_y + amplitude sin(k x) cos(w t), k = 2 pi / wavelength,
    w = 2 pi frequency; the velocity is the formula's time derivative (m/s).
    """
    k = 2.0 * math.pi / wavelength
    w = 2.0 * math.pi * frequency
    x = np.asarray(x0, dtype=np.float64) + speed * t
    y = rest_y + amplitude * np.sin(k * x) * math.cos(w * t)
    vy = amplitude * (k * speed * np.cos(k * x) * math.cos(w * t) - w * np.sin(k * x) * math.sin(w * t))
    return np.stack([x, y], axis=1), np.stack([np.full(x.shape, float(speed)), vy], axis=1)


def held_omega(n, omega_max, seed):
    """omega_z (n,) rad/s, uniform in [-omega_max, omega_max], drawn once (Fig. 9's random spins)."""
    return np.random.default_rng(seed).uniform(-omega_max, omega_max, n)


class PrescribedWave:
    """The water of a ``kind = "wave"`` scene; :meth:`arrays` gives one frame's cache attributes."""

    def __init__(self, scene):
        from foamfx.solver.angular import scene_inertia
        from foamfx.solver.flip import make_grid

        m = scene.model
        self.scene = scene
        self.section = p = m.prescribed
        self.fps = m.scene.fps
        self.grid = g = make_grid(m.domain)
        self.particle_volume = g.cell_volume / PARTICLES_PER_CELL  # as the solver's seeding
        self.particle_mass = m.solver.density * self.particle_volume
        self.particle_radius = 0.25 * g.dx
        inertia = scene_inertia(m.angular, g.dx, self.particle_mass, g.is_2d) if m.angular.enabled else None
        self.angular = None if inertia is None else SimpleNamespace(inertia=inertia)
        self.x0 = p.origin[0] + p.spacing * np.arange(p.particles)
        self.z = g.mid_plane_z() if g.is_2d else g.origin_array[2] + 0.5 * g.size[2]
        self.omega = np.zeros((p.particles, 3))
        self.omega[:, 2] = held_omega(p.particles, p.omega_max, m.scene.seed)
        self._check_inside()

    def _motion(self, t):
        p = self.section
        return wave_motion(self.x0, t, p.speed, p.amplitude, p.wavelength, p.frequency, p.origin[1])

    def _check_inside(self):
        """SceneError unless every particle stays inside the domain (checked frame by frame)."""
        first, last = self.scene.model.scene.frames
        lower, upper = self.grid.origin_array[:2], (self.grid.origin_array + self.grid.size)[:2]
        where = f"{self.scene.path}" + (f" [preset {self.scene.preset}]" if self.scene.preset else "")
        for f in range(first, last + 1):
            xy, _ = self._motion((f - first) / self.fps)
            if (xy < lower).any() or (xy > upper).any():
                lo, hi = xy.min(axis=0), xy.max(axis=0)
                raise SceneError(f"{where}: prescribed: the wave leaves the domain at frame {f} (x "
                                 f"{lo[0]:.3g}..{hi[0]:.3g} m, y {lo[1]:.3g}..{hi[1]:.3g} m; domain x "
                                 f"{lower[0]:.3g}..{upper[0]:.3g}, y {lower[1]:.3g}..{upper[1]:.3g})")

    def arrays(self, frame):
        """The cache attributes of ``frame`` (WATER_ATTRIBUTES names -> arrays)."""
        first = self.scene.model.scene.frames[0]
        t = (frame - first) / self.fps
        n = self.x0.shape[0]
        x = np.full((n, 3), self.z)
        v = np.zeros((n, 3))
        x[:, :2], v[:, :2] = self._motion(t)
        accel = np.zeros((n, 3))
        if frame > first:
            _, v_prev = self._motion(t - 1.0 / self.fps)
            accel[:, :2] = (v[:, :2] - v_prev) * self.fps
        inertia = self.angular.inertia if self.angular is not None else 0.0
        return {"id": np.arange(n, dtype=np.int64), "position": x, "velocity": v, "omega": self.omega,
                "angular_momentum": inertia * self.omega, "acceleration": np.linalg.norm(accel, axis=1),
                "acceleration_vector": accel}


def simulate_prescribed(scene, out, force=False, quiet=False, cache_precision=None):
    """Write (or complete) ``OUT/water`` of a prescribed scene; returns ``foamfx sim``'s summary dict."""
    from foamfx.scene.storage import precision_of
    from foamfx.solver.manifest import build_manifest, clear_water, fingerprint

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CacheError(f"{out}: --out exists and is not a directory")
    water_dir = out / "water"
    if force:
        clear_water(water_dir)
    water = PrescribedWave(scene)
    existing = set()
    if (water_dir / cache_io.MANIFEST).exists():
        old = cache_io.open(water_dir)
        if old.manifest.get("fingerprint") != fingerprint(scene):
            raise SceneError(f"{water_dir}: holds a cache of a different scene or parameters "
                             f"(was {old.manifest.get('scene', {}).get('name')!r}); use --force to start over")
        existing = set(old.frames)
    writer = cache_io.CacheWriter(water_dir, cache_io.WATER_ATTRIBUTES, precision_of(scene.model, cache_precision))
    failures = FailureLog()
    writer.write_manifest(build_manifest(scene, water, failures))
    first, last = scene.model.scene.frames
    started = time.perf_counter()
    todo = [f for f in range(first, last + 1) if f not in existing]
    for f in tqdm(todo, unit="frame", disable=quiet, desc=f"prescribed {scene.model.scene.name}",
                  dynamic_ncols=True):
        t0 = time.perf_counter()
        arrays = water.arrays(f)
        writer.write_frame(f, arrays, {"time": (f - first) / water.fps, "seconds": time.perf_counter() - t0,
                                       "substeps": 0, "prescribed": scene.model.prescribed.kind})
    return {"out": str(water_dir), "frames": (first, last), "resumed_from": max(existing) if existing else None,
            "particles": int(water.x0.shape[0]), "seconds": time.perf_counter() - started,
            "failures": failures.as_dict(), "frame_stats": [], "timings": []}
