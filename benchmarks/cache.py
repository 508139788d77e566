"""Cache frame codecs on real caches: bytes per particle per frame, write and read seconds.

Reads frames of real shots (by default the dam break and the tornado at
``--preset preview``, water and foam, made under ``--work`` with ``foamfx
sim`` and ``foamfx foam`` when not there yet) and writes and reads each
sampled frame again, in this process, through:

* ``format 1 (before)``: the old code path, an uncompressed ``.npz``
  (``np.savez`` into an atomic file, fsynced; read by ``foamfx.io.cache`` as a
  format 1 frame, every attribute a fresh array);
* ``format 2 lossless`` and ``format 2 quantized``: ``foamfx.io.cache.CacheWriter``
  (atomic, fsynced) and ``Frame.read`` into arrays kept from frame to frame,
  as the foam pass reads;
* with ``--candidates``, the other libraries and settings considered, on the
  raw attribute arrays in memory (no file, no L residual): Blosc2 with LZ4 and
  ZSTD levels and filters, zstandard with a numpy byte shuffle, numcodecs'
  Blosc and Zstd. A library that is not installed is skipped.

Times are medians over the sampled frames and ``--repeat`` rounds, the
codecs taking turns within a round so that the machine's load falls on all
alike; ``*_vs_before`` is the ratio to format 1 in the same run. CPU
seconds (the process's, all threads) are given beside the wall seconds:
on a loaded machine they are the steadier figure.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DESCRIPTION = "cache codecs on real water and foam frames: B/particle, write and read s, format 1 vs 2"
ROOT = Path(__file__).resolve().parent.parent
SHOTS = {"dam_break": ROOT / "houdini_style_scenes" / "dam_break.toml",
         "tornado": ROOT / "houdini_style_scenes" / "tornado.toml"}


def add_arguments(parser):
    parser.add_argument("--shots", type=Path, nargs="*",
                        help="shot folders (OUT holding water/ and maybe foam/); default: the dam break and "
                             "tornado preview shots under --work, simulated first when missing")
    parser.add_argument("--work", type=Path, default=ROOT / "out" / "bench_cache",
                        help="where the default shots are made (kept for the next run)")
    parser.add_argument("--preset", default="preview", help="preset of the default shots")
    parser.add_argument("--frames", type=int, default=4, help="frames sampled per cache, evenly over those with particles")
    parser.add_argument("--repeat", type=int, default=3, help="rounds over the sampled frames")
    parser.add_argument("--candidates", action="store_true", help="also the other codec candidates, in memory")


def make_shot(name, scene, work, preset):
    out = work / name
    env = {**os.environ}
    if not (out / "water" / "manifest.json").exists() or len(list((out / "water").glob("frame_*.npz"))) < 2:
        subprocess.run([sys.executable, "-m", "foamfx", "sim", str(scene), "--preset", preset, "--out", str(out),
                        "--quiet"], check=True, env=env)
    if not (out / "foam" / "manifest.json").exists():
        subprocess.run([sys.executable, "-m", "foamfx", "foam", str(scene), "--preset", preset, "--water", str(out),
                        "--out", str(out), "--quiet"], check=True, env=env)
    return out


def sample(cache, count):
    """``count`` frame numbers spread evenly over the frames that hold particles, the first frame
    (the seeded state: velocities and spins still zero) left out when there are others."""
    full = [f for f in cache.frames if cache[f].count > 0]
    full = full[1:] if len(full) > 1 else full
    if len(full) <= count:
        return full
    return [full[int(round(i))] for i in np.linspace(0, len(full) - 1, count)]


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


class FileCodec:
    """A format's real write and read path over files in ``folder``."""

    def __init__(self, name, cache, folder, precision):
        from foamfx.io import cache as cache_io

        self.name, self.cache_io = name, cache_io
        self.precision = precision  # None: format 1
        self.folder = Path(folder)
        self.writer = cache_io.CacheWriter(self.folder, cache.attributes, precision or "lossless")
        manifest = {k: v for k, v in cache.manifest.items() if k != "attributes"}
        self.writer.write_manifest(manifest)
        if precision is None:  # a manifest as format 1 wrote it
            m = json.loads((self.folder / "manifest.json").read_text())
            m["format_version"] = 1
            m.pop("compression", None)
            (self.folder / "manifest.json").write_text(json.dumps(m))
        self.attributes = cache.attributes
        self.kept = {}

    def write(self, frame, arrays, meta):
        if self.precision is None:  # the code of CacheWriter.write_frame before format 2
            from foamfx.io.atomic import atomic_open

            out = {k: np.ascontiguousarray(a) for k, a in arrays.items()}
            out["__meta__"] = np.array(json.dumps({**meta, "frame": frame, "count": len(arrays["id"])}))
            with atomic_open(self.folder / self.cache_io.frame_filename(frame)) as f:
                np.savez(f, **out)
        else:
            self.writer.write_frame(frame, arrays, meta)

    def read(self, frame):
        fr = self.cache_io.Cache(self.folder)[frame]
        if self.precision is None:
            arrays = {name: fr[name] for name in fr}  # np.load: fresh arrays, as format 1 was read
        else:
            arrays = {}
            for name in fr:
                shape, dtype = fr.shape(name), fr.dtype(name)
                kept = self.kept.get(name)
                if kept is None or kept.size < int(np.prod(shape)):
                    kept = self.kept[name] = np.empty(int(np.prod(shape)) * 5 // 4 + 1, dtype=dtype)
                arrays[name] = fr.read(name, kept[:int(np.prod(shape))].reshape(shape))
        fr.close()
        return arrays

    def size(self, frame):
        return (self.folder / self.cache_io.frame_filename(frame)).stat().st_size


def _shuffled(a):
    """Bytes of ``a`` with byte k of every row together (what a shuffle filter does)."""
    rows = a.reshape(len(a), -1).view(np.uint8)
    return np.ascontiguousarray(rows.T)


def candidate_codecs():
    """{name: (encode(array) -> bytes, decode(bytes, like) -> array)} of the libraries installed."""
    found = {}
    try:
        import blosc2

        def b2(codec, clevel, filters):
            def enc(a):
                ts = a.dtype.itemsize * (a.shape[1] if a.ndim == 2 else 1)
                return blosc2.compress2(np.ascontiguousarray(a), codec=codec, clevel=clevel, filters=list(filters),
                                        filters_meta=[0] * len(filters), typesize=ts, nthreads=2)

            def dec(buf, like):
                out = np.empty_like(like)
                blosc2.decompress2(buf, dst=out)
                return out
            return enc, dec
        F, C = blosc2.Filter, blosc2.Codec
        found["blosc2 lz4 shuffle"] = b2(C.LZ4, 5, [F.SHUFFLE])
        found["blosc2 zstd1 shuffle"] = b2(C.ZSTD, 1, [F.SHUFFLE])
        found["blosc2 zstd1 bitshuffle"] = b2(C.ZSTD, 1, [F.BITSHUFFLE])
        found["blosc2 zstd1 shuffle+bytedelta"] = b2(C.ZSTD, 1, [F.SHUFFLE, F.BYTEDELTA])
        found["blosc2 zstd3 shuffle+bytedelta"] = b2(C.ZSTD, 3, [F.SHUFFLE, F.BYTEDELTA])
    except ImportError:
        pass
    try:
        import zstandard

        for level in (1, 3):
            def enc(a, level=level):
                return zstandard.ZstdCompressor(level=level, threads=2).compress(_shuffled(a).tobytes())

            def dec(buf, like):
                raw = np.frombuffer(zstandard.ZstdDecompressor().decompress(buf), dtype=np.uint8)
                rows = len(like)
                return np.ascontiguousarray(raw.reshape(-1, rows).T).view(like.dtype).reshape(like.shape)
            found[f"zstandard {level} + numpy shuffle"] = (enc, dec)
    except ImportError:
        pass
    try:
        import numcodecs

        blosc = numcodecs.Blosc(cname="zstd", clevel=1, shuffle=numcodecs.Blosc.SHUFFLE)
        zstd = numcodecs.Zstd(level=1)
        found["numcodecs blosc1 zstd1 shuffle"] = (lambda a: blosc.encode(np.ascontiguousarray(a)),
                                                   lambda buf, like: blosc.decode(buf, out=np.empty_like(like)))
        found["numcodecs zstd1"] = (lambda a: zstd.encode(np.ascontiguousarray(a)),
                                    lambda buf, like: np.frombuffer(zstd.decode(buf), like.dtype).reshape(like.shape))
    except ImportError:
        pass
    return found


def bench_cache(shot, cache, args):
    frames = sample(cache, args.frames)
    if not frames:
        return []
    data = {}
    for f in frames:
        fr = cache[f]
        data[f] = ({name: np.array(fr[name]) for name in fr},
                   {k: v for k, v in fr.meta.items() if k not in ("encoding", "frame", "count")})
        fr.close()
    particles = sum(len(d[0]["id"]) for d in data.values())
    rows = []
    with tempfile.TemporaryDirectory(prefix="foamfx-bench-cache-") as tmp:
        codecs = [FileCodec("format 1 (before)", cache, Path(tmp) / "v1", None),
                  FileCodec("format 2 lossless", cache, Path(tmp) / "lossless", "lossless"),
                  FileCodec("format 2 quantized", cache, Path(tmp) / "quantized", "quantized")]
        times = {c.name: {"w": [], "r": [], "wc": [], "rc": []} for c in codecs}
        for _ in range(args.repeat):
            for f, (arrays, meta) in data.items():
                for c in codecs:
                    w, wc = _timed(lambda: c.write(f, arrays, meta))
                    r, rc = _timed(lambda: c.read(f))
                    t = times[c.name]
                    t["w"].append(w), t["r"].append(r), t["wc"].append(wc), t["rc"].append(rc)
        for c in codecs:  # the lossless round trip is checked here too: the figures are of real frames
            if c.precision != "quantized":
                for f, (arrays, _) in data.items():
                    back = c.read(f)
                    assert all(np.array_equal(back[k].view(np.uint8), np.ascontiguousarray(a).view(np.uint8))
                               for k, a in arrays.items()), f"{c.name}: frame {f} did not round-trip"
            size = sum(c.size(f) for f in frames)
            rows.append(_row(shot, cache.kind, particles / len(frames), c.name, size / particles, times[c.name]))
    if args.candidates:
        cands = candidate_codecs()
        times = {name: {"w": [], "r": [], "wc": [], "rc": []} for name in cands}
        sizes = dict.fromkeys(cands, 0)
        for rep in range(args.repeat):
            for f, (arrays, _) in data.items():
                for name, (enc, dec) in cands.items():
                    out = {}
                    w, wc = _timed(lambda: out.update({k: enc(a) for k, a in arrays.items()}))
                    r, rc = _timed(lambda: [dec(b, arrays[k]) for k, b in out.items()])
                    if rep == 0:
                        sizes[name] += sum(len(b) for b in out.values())
                        assert all(np.array_equal(dec(b, arrays[k]), arrays[k]) for k, b in out.items()), name
                    t = times[name]
                    t["w"].append(w), t["r"].append(r), t["wc"].append(wc), t["rc"].append(rc)
        for name in cands:
            rows.append(_row(shot, cache.kind, particles / len(frames), f"{name} (in memory)",
                             sizes[name] / particles, times[name]))
    before = rows[0]
    for r in rows:
        r["write_vs_before"] = r["write_s"] / before["write_s"]
        r["read_vs_before"] = r["read_s"] / before["read_s"]
    return rows


def _row(shot, kind, particles, codec, bpp, t):
    return {"shot": shot, "kind": kind, "particles": int(particles), "codec": codec, "B_per_particle": bpp,
            "write_s": float(np.median(t["w"])), "read_s": float(np.median(t["r"])),
            "write_cpu_s": float(np.median(t["wc"])), "read_cpu_s": float(np.median(t["rc"])),
            "load": round(os.getloadavg()[0], 1)}


def run(args):
    from foamfx.io import cache as cache_io

    shots = args.shots
    if not shots:
        args.work.mkdir(parents=True, exist_ok=True)
        shots = [make_shot(name, scene, args.work, args.preset) for name, scene in SHOTS.items()]
    rows = []
    for shot in shots:
        for c in cache_io.open_shot(shot):
            rows += bench_cache(Path(shot).name, c, args)
    return rows
