"""Particle caches on disk: the contract between the solver and everything else.

Layout (see docs/cache_format.md)::

    OUT/water/manifest.json        scene, resolved parameters, version, fps, dx, domain
    OUT/water/frame_000001.npz     every particle attribute of frame 1
    OUT/water/frame_000002.npz     ...
    OUT/foam/...                   the foam cache, same layout

A frame file is a zip holding ``__meta__.npy`` (a JSON string with the frame
number, time in seconds, solver statistics and how each attribute is encoded)
and one Blosc2-compressed member per attribute (format 2,
:mod:`foamfx.io.cache_codec`: lossless by default, or quantized within stated
bounds). Frames of format 1 (an uncompressed ``.npz``, one ``.npy`` per
attribute) still open, also inside a cache resumed across the change. Files
are read with ``allow_pickle=False``: a cache from elsewhere cannot run code.
Every file is written atomically, so a frame that exists is complete.

Readers use :func:`open`::

    water = foamfx.io.cache.open("out/dam_break")      # OUT or OUT/water
    for frame in water:                              # frames in order
        x = frame["position"]                        # (n, 3) float32, metres
    water[12]["omega"]                               # by frame number

This module imports nothing from the solver: foam, exporters and the renderer
depend on it, never on :mod:`foamfx.solver`.
"""

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foamfx.io import cache_codec, cache_schema
from foamfx.core.paths import check_readable
from foamfx.io.atomic import atomic_open, remove_stale_temporaries
from foamfx.core.errors import CacheError, NumericalError, OutputError

#: Format 2: Blosc2-compressed frames (foamfx.io.cache_codec). Readers take format 1 caches
#: too; a manifest of format 2 may list frames of either layout (a resumed old cache).
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
MANIFEST = "manifest.json"
FRAME_PATTERN = re.compile(r"^frame_(\d{6})\.npz$")
META_KEY = "__meta__"


@dataclass(frozen=True)
class Attribute:
    """One per-particle attribute: dtype, components per particle, unit, meaning."""

    name: str
    dtype: str
    components: int
    units: str
    description: str

    def shape(self, n):
        return (n,) if self.components == 1 else (n, self.components)


#: Water whose ``acceleration`` stays below this (m/s^2, about g / 100) is still: a tank at rest
#: reads below it almost everywhere (docs/cache_format.md), water hitting a wall or a pool
#: reads more than 100 times it.
STILL_WATER_ACCELERATION = 0.1

#: Attributes of every water frame. The foam pass reads exactly these.
WATER_ATTRIBUTES = {
    a.name: a
    for a in [
        Attribute("id", "int64", 1, "", "persistent particle id, unique over the whole shot"),
        Attribute("position", "float32", 3, "m", "world-space position"),
        Attribute("velocity", "float32", 3, "m/s", "velocity"),
        Attribute("omega", "float32", 3, "rad/s", "angular velocity, Eq. (13)"),
        Attribute("angular_momentum", "float32", 3, "kg m^2/s", "angular momentum L, Eq. (12)"),
        Attribute("acceleration", "float32", 1, "m/s^2",
                  "d = |v(t_f) - v(t_f-1)| / frame dt: the acceleration over the whole frame, after "
                  "every projection, collision and wall step (paper §3.1.1); still water < 0.1 m/s^2"),
        Attribute("acceleration_vector", "float32", 3, "m/s^2",
                  "(v(t_f) - v(t_f-1)) / frame dt, the vector whose length is acceleration"),
    ]
}


#: Foam motion types (Ihmsen et al. 2012), decided again at every substep of the foam motion
#: from the water around a particle; stored in ``foam_type``. ``fast_surface`` is surface foam on
#: water at least ``foam.motion.fast_speed`` fast (code 2, named "wave" in older caches: the code
#: is unchanged, so old caches read the same). The paper's wave foam is foam *born* in C*
#: (Eq. 10): ``birth_criterion`` 1, kept for life.
FOAM_TYPES = {"spray": 0, "surface": 1, "fast_surface": 2, "bubble": 3}
#: Why a foam particle was born, stored in ``birth_criterion``: in the
#: acceleration region C only (Eq. 6), or in the wave region C* (Eq. 10).
BIRTH_CRITERIA = {"acceleration": 0, "wave": 1}

#: Attributes of every foam frame (written by the foam pass; exporters and the
#: renderer treat any further attribute in a manifest generically).
FOAM_ATTRIBUTES = {
    a.name: a
    for a in [
        Attribute("id", "int64", 1, "", "persistent foam particle id, unique within the foam cache"),
        Attribute("position", "float32", 3, "m", "world-space position"),
        Attribute("velocity", "float32", 3, "m/s", "velocity, Eq. (15) included"),
        Attribute("foam_type", "int32", 1, "", "motion type: 0 spray, 1 surface, 2 fast surface, 3 bubble (FOAM_TYPES)"),
        Attribute("lifespan", "float32", 1, "s", "remaining life; the particle dissolves at 0 (§3.2.3)"),
        Attribute("age", "float32", 1, "s", "time since birth"),
        Attribute("birth_frame", "int32", 1, "", "frame the particle was born in"),
        Attribute("birth_criterion", "int32", 1, "", "0 acceleration region C, 1 wave region C*: wave foam (BIRTH_CRITERIA)"),
        Attribute("omega", "float32", 3, "rad/s", "the water's kernel-weighted angular velocity at the particle"),
        Attribute("angular_momentum", "float32", 3, "kg m^2/s", "L = I_f omega of the foam particle"),
        Attribute("omega_pf", "float32", 3, "rad/s",
                  "weighted relative angular velocity about the water particles, Eq. (14)"),
        Attribute("opacity", "float32", 1, "", "0..1: ramps in after birth and out before death"),
    ]
}


#: What numpy and zipfile raise on a damaged .npz (a flipped byte, a torn or foreign file): every
#: reader of cache frames, checkpoints and import states maps these to CacheError, the one error
#: type of a broken cache file.
BROKEN_FILE_ERRORS = cache_schema.BROKEN_FILE_ERRORS


def frame_filename(frame):
    return f"frame_{int(frame):06d}.npz"


def _check_finite(name, array, path):
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        bad = int((~np.isfinite(array)).sum())
        raise NumericalError(f"{path}: {name}: {bad} NaN/Inf values; refusing to write them")


class CacheWriter:
    """Writes a cache folder: the manifest, then one frame file at a time."""

    def __init__(self, folder, attributes, precision=cache_codec.DEFAULT_PRECISION):
        if precision not in cache_codec.PRECISIONS:
            raise ValueError(f"cache precision {precision!r}: one of {', '.join(cache_codec.PRECISIONS)}")
        self.folder = Path(folder)
        self.attributes = dict(attributes)
        self.precision = precision
        self._context = {}
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:  # a file where the cache folder goes, a read-only disk
            raise OutputError(f"{self.folder}: cannot create the cache folder ({e.strerror or e})") from None
        remove_stale_temporaries(self.folder)

    def encode_for(self, manifest):
        """Take the manifest fields the encoder uses (``dx``, the domain's origin, ``particle_inertia``)
        from ``manifest``, for frames written before the manifest itself is."""
        self._context = {"dx": manifest.get("dx"), "origin": (manifest.get("domain") or {}).get("origin"),
                         "particle_inertia": manifest.get("particle_inertia")}

    def write_manifest(self, manifest, sync=None):
        """Write manifest.json atomically (``sync``: as for :meth:`write_frame`)."""
        manifest = dict(manifest)
        manifest["format_version"] = FORMAT_VERSION
        manifest["compression"] = cache_codec.settings(self.precision)
        self.encode_for(manifest)
        manifest["attributes"] = {
            a.name: {"dtype": a.dtype, "components": a.components, "units": a.units,
                     "description": a.description}
            for a in self.attributes.values()
        }
        text = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
        if sync is None:
            with atomic_open(self.folder / MANIFEST, "w") as f:
                f.write(text)
        else:
            sync.write(self.folder / MANIFEST, lambda f: f.write(text), mode="w")

    def write_frame(self, frame, arrays, meta=None, sync=None):
        """Write ``frame`` atomically. ``arrays`` holds every declared attribute.

        Arrays are cast to the declared dtype (float32 for exports); a missing
        or extra attribute, a wrong length or a NaN/Inf is refused. With a
        :class:`foamfx.io.atomic.BackgroundSync` (the solver's) the file is written
        and fsynced on its thread, overlapping the next frame's simulation; the
        arrays handed over must then not change in place until it is written
        (the casts are copies; pass an array already of its dtype as a copy), and
        the return value is the :class:`threading.Event` set once it is (else the path).
        """
        path = self.folder / frame_filename(frame)
        missing = set(self.attributes) - set(arrays)
        extra = set(arrays) - set(self.attributes)
        if missing or extra:
            raise ValueError(f"{path}: attributes missing {sorted(missing)}, undeclared {sorted(extra)}")
        n = None
        out = {}
        for name, spec in self.attributes.items():
            a = np.ascontiguousarray(arrays[name], dtype=spec.dtype)
            n = a.shape[0] if n is None else n
            if a.shape != spec.shape(n):
                raise ValueError(f"{path}: {name}: shape {a.shape}, expected {spec.shape(n)}")
            _check_finite(name, a, path)
            out[name] = a
        meta = dict(meta or {})
        meta["frame"] = int(frame)
        meta["count"] = int(n or 0)
        attributes, precision, context = self.attributes, self.precision, dict(self._context)

        def fill(f):  # on the background thread when there is one: the compression overlaps too
            members, encoding = cache_codec.encode(out, attributes, precision, context)
            header = np.array(json.dumps({**meta, "encoding": encoding}, sort_keys=True))
            cache_codec.write_frame_zip(f, members, header)

        if sync is None:
            with atomic_open(path) as f:
                fill(f)
            return path
        return sync.write(path, fill)


class Frame:
    """One frame of a cache: a read-only mapping from attribute name to array.

    Arrays are read on first use and kept; they are read-only (copy one to
    change it), so a script cannot change what later reads see. Use as a
    context manager (``with cache[f] as frame:``) to close the file at once.
    """

    def __init__(self, path: "str | Path", names) -> None:
        """``names``: the attribute names, or the manifest's ``{name: Attribute}`` to check the file against."""
        self.path = Path(path)
        self._names = list(names)
        self._specs = dict(names) if isinstance(names, dict) else {
            n: WATER_ATTRIBUTES.get(n) or FOAM_ATTRIBUTES.get(n) for n in self._names}
        self._arrays = {}
        check_readable(self.path, error=CacheError, missing="frame file is missing")
        try:
            self._npz = np.load(self.path, allow_pickle=False)
            if not isinstance(self._npz, np.lib.npyio.NpzFile):
                raise CacheError(f"{self.path}: not a frame file (a bare array, not an .npz of attributes)")
            members = set(self._npz.files)
            self.meta = json.loads(str(self._npz[META_KEY])) if META_KEY in members else {}
        except FileNotFoundError:
            raise CacheError(f"{self.path}: frame file is missing") from None
        except BROKEN_FILE_ERRORS as e:
            raise CacheError(f"{self.path}: corrupt or truncated frame file ({_short(e)})") from None
        #: {name: encoding record} of a format 2 frame (foamfx.io.cache_codec), None for format 1
        self.encoding = None
        stored = set(self._npz.zip.namelist())
        if any(m.endswith(cache_codec.SUFFIX) for m in stored):
            self._check_compressed(stored)
            return
        absent = [n for n in self._names if n not in members]
        if absent:
            raise CacheError(f"{self.path}: attribute {absent[0]!r} missing from frame file")
        if isinstance(names, dict) and META_KEY in members:
            meta = cache_schema.validate_frame_meta(self.meta, self.path)
            cache_schema.check_frame_members(self._npz.zip, names, meta.count, self.path)

    def _check_compressed(self, members):
        """A format 2 frame's ``__meta__`` and encoding records against the manifest, every stored
        member present (each member's chunk headers are checked when it is read, before decoding)."""
        cache_schema.validate_frame_meta(self.meta, self.path)
        self.encoding = cache_codec.validate_encoding(self.meta.get("encoding"), self._specs,
                                                      f"{self.path}: __meta__.encoding")
        for name in self._names:
            if self.encoding[name]["stored"] != "derived" and cache_codec.compressed_member(name) not in members:
                raise CacheError(f"{self.path}: attribute {name!r} missing from frame file")

    @property
    def frame(self) -> int:
        """The frame number."""
        return int(self.meta.get("frame", -1))

    @property
    def time(self) -> float:
        """Simulated time of this frame in seconds."""
        return float(self.meta.get("time", float("nan")))

    def __len__(self):
        return len(self._names)

    def __iter__(self):
        return iter(self._names)

    def keys(self):
        return list(self._names)

    def items(self):
        return [(k, self[k]) for k in self._names]

    def __contains__(self, name):
        return name in self._names

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._names:
            raise KeyError(f"{name!r}: not an attribute of this cache (has {', '.join(self._names)})")
        if name not in self._arrays:
            array = self.read(name)
            array.flags.writeable = False
            self._arrays[name] = array
        return self._arrays[name]

    def read(self, name: str, out: "np.ndarray | None" = None) -> np.ndarray:
        """Attribute ``name`` decoded into ``out`` (its declared dtype and shape; C-contiguous),
        or into a new array when ``out`` is None. A reader keeping ``out`` from frame to frame
        (the foam pass) decodes without allocating."""
        if name not in self._names:
            raise KeyError(f"{name!r}: not an attribute of this cache (has {', '.join(self._names)})")
        if self.encoding is None:
            try:
                a = self._arrays[name] if name in self._arrays else self._npz[name]
            except BROKEN_FILE_ERRORS as e:
                raise CacheError(f"{self.path}: attribute {name!r} is corrupt ({_short(e)})") from None
            if out is None:
                return a
            np.copyto(out, a, casting="no")
            return out
        spec, record = self._specs[name], self.encoding[name]
        shape = spec.shape(self.count)
        if out is not None and (out.dtype != np.dtype(spec.dtype) or out.shape != shape or not out.flags.c_contiguous):
            raise ValueError(f"{name}: out is {out.dtype} {out.shape}, the frame holds {spec.dtype} "
                             f"{shape} (C-contiguous)")
        if record["stored"] == "derived":
            return cache_codec.finish(record, None, np.empty(shape, spec.dtype) if out is None else out,
                                      self.__getitem__)
        member = cache_codec.compressed_member(name)
        try:
            data = self._npz.zip.read(member)  # checks the zip's CRC-32: a flipped bit is caught here
        except BROKEN_FILE_ERRORS as e:
            raise CacheError(f"{self.path}: attribute {name!r} is corrupt ({_short(e)})") from None
        dtype = cache_codec.storage_dtype(record, spec.dtype)
        table = cache_codec.chunk_table(data, self.path, member)
        expected = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if sum(t[2] for t in table) != expected:  # before anything is allocated for it
            raise CacheError(f"{self.path}: attribute {name!r}: {sum(t[2] for t in table)} bytes compressed "
                             f"inside, the manifest and __meta__.count say {expected}")
        if out is None:
            out = np.empty(shape, dtype=spec.dtype)
        stored = out if dtype == out.dtype else np.empty(out.shape, dtype=dtype)
        cache_codec.decode_into(data, table, stored, self.path, member)
        return cache_codec.finish(record, stored, out, self.__getitem__)

    @property
    def compressed(self) -> bool:
        """Whether this frame is of format 2 (Blosc2 members) rather than format 1 (.npy members)."""
        return self.encoding is not None

    @property
    def storage(self) -> tuple:
        """(codec, precision) of this frame file: ("blosc2", "lossless" | "quantized") or ("none", "lossless")."""
        if self.encoding is None:
            return "none", "lossless"
        return cache_codec.CODEC_NAME, cache_codec.precision_of(self.encoding)

    def shape(self, name: str) -> tuple:
        """Declared shape of attribute ``name`` in this frame (count rows)."""
        return self._specs[name].shape(self.count)

    def dtype(self, name: str) -> np.dtype:
        """Declared dtype of attribute ``name``."""
        return np.dtype(self._specs[name].dtype)

    @property
    def count(self) -> int:
        """Number of particles in this frame."""
        return int(self.meta["count"]) if "count" in self.meta else len(self["id"])

    def close(self) -> None:
        """Close the frame file (arrays already read stay usable)."""
        self._npz.close()

    def __enter__(self) -> "Frame":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self):
        return f"<Frame {self.frame} of {self.path.parent}: {self.count} particles>"


def _short(e):
    return str(e).splitlines()[0] if str(e) else type(e).__name__


class Cache:
    """A cache folder opened for reading (see :func:`open`).

    ``cache[frame]`` is a :class:`Frame`; ``cache.frames`` the frame numbers on
    disk; the manifest's common fields are properties (``fps``, ``dx``,
    ``particle_radius``, ...), the whole manifest is ``cache.manifest``.
    A context manager too (``with foamfx.cache.open(DIR) as water:``).
    """

    def __init__(self, folder: "str | Path") -> None:
        self.folder = Path(folder)
        manifest_path = self.folder / MANIFEST
        if os.path.lexists(manifest_path):
            check_readable(manifest_path, error=CacheError)
        try:
            self.manifest = json.loads(manifest_path.read_text())
        except FileNotFoundError:
            raise CacheError(f"{manifest_path}: no cache manifest here") from None
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
            raise CacheError(f"{manifest_path}: corrupt manifest ({_short(e)})") from None
        except OSError as e:  # a directory or an unreadable file in its place
            raise CacheError(f"{manifest_path}: cannot read the manifest ({e.strerror})") from None
        if not isinstance(self.manifest, dict) or "attributes" not in self.manifest:
            raise CacheError(f"{manifest_path}: attributes: missing from manifest")
        version = self.manifest.get("format_version")
        if version not in READABLE_VERSIONS:
            raise CacheError(f"{manifest_path}: format_version: {version!r}, this foamfx reads "
                             f"{' and '.join(map(str, READABLE_VERSIONS))}")
        cache_schema.validate_manifest(self.manifest, manifest_path)
        self.attributes = {
            name: Attribute(name, spec["dtype"], int(spec["components"]), spec.get("units", ""),
                            spec.get("description", ""))
            for name, spec in self.manifest["attributes"].items()
        }

    @property
    def kind(self) -> str:
        """``"water"`` or ``"foam"``."""
        return self.manifest.get("kind", self.folder.name)

    @property
    def frames(self) -> list:
        """Sorted frame numbers whose files exist (each is complete: writes are atomic)."""
        found = []
        for p in self.folder.iterdir():
            m = FRAME_PATTERN.match(p.name)
            if m:
                found.append(int(m.group(1)))
        return sorted(found)

    @property
    def fps(self) -> float:
        """Frames per second of the shot."""
        return float(self.manifest["fps"])

    @property
    def dx(self) -> float:
        """The water's grid spacing, m."""
        return float(self.manifest["dx"])

    @property
    def frame_range(self) -> tuple:
        """(first, last) frame of the shot as the manifest gives it (frames on disk: :attr:`frames`)."""
        return int(self.manifest["frame_start"]), int(self.manifest["frame_end"])

    @property
    def particle_radius(self) -> float:
        """Particle radius, m (the foam's splat radius in a foam cache)."""
        return float(self.manifest["particle_radius"])

    @property
    def particle_mass(self) -> "float | None":
        """A water particle's mass, kg (None in a foam cache)."""
        value = self.manifest.get("particle_mass")
        return None if value is None else float(value)

    @property
    def cameras(self) -> list:
        """The shot's cameras as the manifest records them (dicts)."""
        return list(self.manifest.get("cameras") or [])

    @property
    def parameters(self) -> dict:
        """The whole resolved scene the cache was made from (water caches)."""
        return dict(self.manifest.get("parameters") or {})

    def path(self, frame: int) -> Path:
        """The file of ``frame`` (whether or not it exists)."""
        return self.folder / frame_filename(frame)

    def has_frame(self, frame: int) -> bool:
        """Whether frame ``frame`` is in the cache (one file check, no folder listing).

        A frame file that is a broken link counts: reading it is then the one-line error,
        never a frame silently skipped.
        """
        return os.path.lexists(self.path(frame))

    def __getitem__(self, frame: int) -> Frame:
        path = self.path(frame)
        if not os.path.lexists(path):
            frames = self.frames
            span = f"{frames[0]}..{frames[-1]}" if frames else "none"
            raise CacheError(f"{path}: frame {frame} not in cache (frames: {span})")
        return Frame(path, self.attributes)

    def __iter__(self):
        for f in self.frames:
            yield self[f]

    def __len__(self):
        return len(self.frames)

    def __enter__(self) -> "Cache":
        return self

    def __exit__(self, *exc) -> None:
        pass  # frames close their own files; nothing is held open by the folder

    def __repr__(self):
        frames = self.frames
        span = f"{frames[0]}-{frames[-1]}" if frames else "empty"
        return f"<Cache {self.kind} {self.folder} frames {span}>"


def open(path: "str | Path", kind: str = "water") -> Cache:  # noqa: A001 - mirrors builtins.open on purpose: foamfx.io.cache.open(DIR)
    """Open a cache for reading.

    ``path`` is either the cache folder itself (``OUT/water``) or a simulation
    output folder holding ``kind`` (``OUT``). Raises :class:`CacheError` with the
    offending path if there is no readable cache.
    """
    path = Path(path)
    if os.path.lexists(path / MANIFEST):
        return Cache(path)
    if os.path.lexists(path / kind / MANIFEST):
        return Cache(path / kind)
    others = [k for k in SHOT_KINDS if k != kind and os.path.lexists(path / k / MANIFEST)]
    if others:
        raise CacheError(f"{path}: no {kind} cache here (it holds {others[0]}/ only)")
    raise no_cache_error(path)


#: The caches a shot folder can hold, in reading order.
SHOT_KINDS = ("water", "foam")


def shot_root(path):
    """The shot folder of ``path``: ``OUT/water`` and ``OUT/foam`` (cache folders) mean ``OUT``."""
    path = Path(path)
    if path.name in SHOT_KINDS and os.path.lexists(path / MANIFEST):
        return path.parent
    return path


def no_cache_error(path):
    """The one "no cache here" error every reading command gives for ``path``."""
    path = Path(path)
    if not path.exists():
        return CacheError(f"{path}: no such file or directory")
    return CacheError(f"{path}: no foamfx cache here (no {MANIFEST} in it, in water/ or in foam/)")


def shot_caches(path: "str | Path") -> dict:
    """``{kind: Cache}`` of the shot folder ``path``: ``path/water`` and ``path/foam``, water first.

    A foam pass written to its own folder (``foamfx foam --out OTHER``) has no
    ``water/`` beside it; its manifest names the water cache it read
    (``"water": {"path": ...}``), which is followed then, so the pass opens,
    renders and exports with its water like any other shot.
    """
    path = Path(path)
    caches = {kind: Cache(path / kind) for kind in SHOT_KINDS if os.path.lexists(path / kind / MANIFEST)}
    if "foam" in caches and "water" not in caches:
        water = cache_schema.foam_water_path(caches["foam"].manifest, caches["foam"].folder / MANIFEST)
        if water and os.path.lexists(Path(water) / MANIFEST):
            caches = {"water": Cache(water), "foam": caches["foam"]}
    return caches


def open_shot(path: "str | Path") -> list:
    """The caches of one shot: ``OUT`` (its water and foam caches) or one cache folder.

    Returns a list of :class:`Cache`, water first; CacheError when there is none.
    See :func:`shot_caches` for a foam pass in a folder of its own.
    """
    path = Path(path)
    if os.path.lexists(path / MANIFEST):
        return [Cache(path)]
    caches = list(shot_caches(path).values())
    if not caches:
        raise no_cache_error(path)
    return caches


def exists(path: "str | Path", kind: str = "water") -> bool:
    """True if ``path`` holds a cache of ``kind`` (the folder or its parent)."""
    path = Path(path)
    return os.path.lexists(path / MANIFEST) or os.path.lexists(path / kind / MANIFEST)


def recode(source, target, precision=cache_codec.DEFAULT_PRECISION):
    """Write the cache folder ``source`` again into ``target`` at ``precision`` (format 2).

    The manifest is kept (its format and compression entries updated), every frame is
    decoded and encoded again, its ``__meta__`` kept. For comparing precisions on one
    shot (benchmarks/cache.py, tests) and for bringing a format 1 cache to format 2.
    """
    src = Cache(source)
    writer = CacheWriter(target, src.attributes, precision)
    writer.write_manifest({k: v for k, v in src.manifest.items() if k != "attributes"})
    for f in src.frames:
        frame = src[f]
        meta = {k: v for k, v in frame.meta.items() if k not in ("encoding", "frame", "count")}
        writer.write_frame(f, {name: frame[name] for name in frame}, meta)
        frame.close()
    return Cache(target)
