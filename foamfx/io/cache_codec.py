"""How a cache frame's attributes are stored: Blosc2-compressed members of the frame's zip.

Format 2 of the particle caches (docs/cache_format.md). A frame file is
still a zip (``frame_NNNNNN.npz``, stored, not deflated) holding
``__meta__.npy`` as before; each attribute ``NAME`` is the member
``NAME.b2``: one or more Blosc2 chunks (``blosc2.compress2``; ZSTD level 1
after a byte shuffle and a byte delta, the shuffle's item being one whole
row, so the same component's bytes of neighbouring particles sit together).
The water is written in the solver's cell order, so neighbours in the file
are neighbours in space and their high bytes repeat; that is what the
shuffle and the delta turn into runs for ZSTD. Blosc2 was chosen by
measurement over zstandard and numcodecs (``python -m benchmarks cache``):
it shuffles, deltas and decodes straight into a preallocated array in C,
on several threads, without holding the GIL.

How each attribute was turned into bytes is written into the frame's
``__meta__["encoding"][NAME]`` (``stored`` says which):

``bits``      the array's own bytes (lossless; ``mantissa_bits`` present when the
              floats were rounded to that many mantissa bits first: quantized).
``residual``  lossless ``angular_momentum`` of the water: the int32 difference of its
              float32 bit pattern from float32(omega * ``scale``), scale being the
              manifest's ``particle_inertia`` (Eq. 13 gives omega = L / I, so most
              differences are 0 or +-1 ulp and compress to almost nothing).
``grid``      quantized positions: int32 steps of ``step`` metres from ``origin``.
``derived``   not stored (quantized only): float32(``of`` * ``scale``), used when that
              is within the attribute's bound for every particle.

Two precisions (``[cache] precision``, ``--cache-precision``): ``lossless``
(the default; every bit comes back) and ``quantized``: positions to within
dx / 1000 (``grid`` of dx / 512, error <= dx / 1024 plus float32 rounding),
every other float attribute to within 0.1 % of its own value (9 mantissa
bits, rounded: error <= 2^-10 = 0.098 %), integers exact. The encoder
checks each bound on the decoded values and stores an attribute losslessly
when it would not hold, so the bounds are guarantees, not estimates.
"""

import zipfile

import blosc2
import numpy as np

from foamfx.core.errors import CacheError

#: The precisions a cache can be written at (docs/cache_format.md, "Compression").
PRECISIONS = ("lossless", "quantized")
DEFAULT_PRECISION = "lossless"
#: Member name suffix of a compressed attribute inside the frame zip.
SUFFIX = ".b2"
CODEC_NAME = "blosc2"
#: Blosc2 settings of every attribute: ZSTD level 1 after SHUFFLE + BYTEDELTA (measured
#: best of ratio and speed on the water and foam caches; benchmarks/cache.py).
CODEC = blosc2.Codec.ZSTD
CLEVEL = 1
FILTERS = (blosc2.Filter.SHUFFLE, blosc2.Filter.BYTEDELTA)
#: Compression threads (Blosc2 splits each chunk into blocks).
THREADS = 2
#: Largest uncompressed chunk; a Blosc2 chunk holds at most 2 GiB.
CHUNK_BYTES = 256 << 20
#: Blosc2's chunk header: enough bytes to read a chunk's sizes.
HEADER_BYTES = 32

#: Quantized positions: a grid of dx / POSITION_DIVISOR, so rounding moves a point at most
#: dx / (2 POSITION_DIVISOR) = dx / 1024 (the bound promised is dx / 1000).
POSITION_DIVISOR = 512
POSITION_TOLERANCE = 1.0 / 1000  # of dx
#: Quantized floats keep this many mantissa bits, rounded: relative error <= 2^-(bits + 1).
MANTISSA_BITS = 9
RELATIVE_TOLERANCE = 1.0e-3
#: A lossless residual is used only when every difference is within this many ulps.
RESIDUAL_LIMIT = 255


def compressed_member(name):
    return f"{name}{SUFFIX}"


def settings(precision):
    """The manifest's ``compression`` entry of a cache written at ``precision``."""
    return {"codec": CODEC_NAME, "blosc2_codec": CODEC.name.lower(), "clevel": CLEVEL,
            "filters": [f.name.lower() for f in FILTERS], "precision": precision,
            "blosc2_version": blosc2.__version__}


# -- encoding -------------------------------------------------------------------------------------

def _compress(array, typesize):
    """Blosc2 chunks of the C-contiguous ``array`` (bytes), each at most CHUNK_BYTES uncompressed."""
    raw = np.ascontiguousarray(array).reshape(-1).view(np.uint8)
    step = max(typesize, CHUNK_BYTES // typesize * typesize)
    parts = [blosc2.compress2(raw[i:i + step], codec=CODEC, clevel=CLEVEL, filters=list(FILTERS),
                              filters_meta=[0] * len(FILTERS), typesize=typesize, nthreads=THREADS)
             for i in range(0, max(raw.size, 1), step)]
    return b"".join(parts)


def round_mantissa(a, bits=MANTISSA_BITS):
    """float32 ``a`` rounded (to nearest, ties to even) to ``bits`` mantissa bits: a new array."""
    u = np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)
    drop = 23 - bits
    half = np.uint32((1 << (drop - 1)) - 1)
    lsb = (u >> np.uint32(drop)) & np.uint32(1)
    mask = np.uint32((0xFFFFFFFF >> drop) << drop)
    return ((u + half + lsb) & mask).view(np.float32)


def round_checked(a):
    """:func:`round_mantissa`, keeping the original value of any element it would move by more
    than RELATIVE_TOLERANCE of itself (subnormals): the bound holds for every element."""
    rounded = round_mantissa(a)
    o = a.astype(np.float64)
    bad = ~(np.abs(rounded.astype(np.float64) - o) <= RELATIVE_TOLERANCE * np.abs(o))
    if bad.any():
        rounded[bad] = a[bad]
    return rounded


def _predicted(of, scale):
    """float32(of * scale), computed in float64: what ``residual`` and ``derived`` predict.

    One ufunc pass with a float64 loop and a float32 output: numpy casts in
    buffers of a few thousand elements, so no (n, 3) float64 temporary is made
    (the numbers of ``(of.astype(float64) * scale).astype(float32)``).
    """
    out = np.empty(of.shape, dtype=np.float32)
    np.multiply(of, np.float64(scale), out=out, dtype=np.float64, casting="same_kind")
    return out


def _relative_ok(decoded, original):
    """Every |decoded - original| <= RELATIVE_TOLERANCE |original| (float64 arithmetic)."""
    o = original.astype(np.float64)
    return bool(np.all(np.abs(decoded.astype(np.float64) - o) <= RELATIVE_TOLERANCE * np.abs(o)))


def encode(arrays, attributes, precision, context):
    """``({member: bytes}, {name: encoding record})`` of one frame's checked arrays.

    arrays : {name: array of the declared dtype and shape}; attributes : {name: Attribute};
    precision : one of PRECISIONS; context : {"dx", "origin", "particle_inertia"} from the
    manifest (any may be None: the encodings needing one are then not used).
    """
    members, records = {}, {}
    inertia = context.get("particle_inertia")
    quantized = precision == "quantized"
    # omega as the reader will see it: the rounded one in quantized mode
    omega = arrays.get("omega")
    if quantized and omega is not None:
        omega = round_checked(omega)
    for name, spec in attributes.items():
        a = arrays[name]
        typesize = a.dtype.itemsize * spec.components
        record, stored = {"stored": "bits"}, a
        if (name == "angular_momentum" and inertia and omega is not None and a.dtype == np.float32
                and "omega" in attributes):
            predicted = _predicted(omega, inertia)
            if quantized and _relative_ok(predicted, a):
                records[name] = {"stored": "derived", "of": "omega", "scale": float(inertia)}
                continue
            if not quantized:
                # wraps around: exact both ways; into the prediction's buffer, no new array
                residual = np.subtract(a.view(np.int32), predicted.view(np.int32), out=predicted.view(np.int32))
                small = residual.size == 0 or (residual.min() >= -RESIDUAL_LIMIT
                                               and residual.max() <= RESIDUAL_LIMIT)
                if small:
                    record, stored = {"stored": "residual", "of": "omega", "scale": float(inertia)}, residual
        if quantized and record["stored"] == "bits" and a.dtype == np.float32:
            if name == "position":  # on the grid, else (no dx, far outside it) every bit kept
                if context.get("dx"):
                    record, stored = _grid(a, float(context["dx"]), context.get("origin"))
            else:
                record, stored = {"stored": "bits", "mantissa_bits": MANTISSA_BITS}, (
                    omega if name == "omega" else round_checked(a))
        members[compressed_member(name)] = _compress(stored, typesize)
        records[name] = record
    return members, records


def _grid(x, dx, origin):
    """Quantized positions: (record, int32 steps), or a ``bits`` record when the bound would not hold."""
    step = dx / POSITION_DIVISOR
    origin = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
    q = np.rint((x.astype(np.float64) - origin) / step)
    if q.size and np.abs(q).max() >= 2**31 - 1:
        return {"stored": "bits"}, x
    q = q.astype(np.int32)
    back = _from_grid(q, origin, step)
    if q.size and np.abs(back.astype(np.float64) - x).max() > POSITION_TOLERANCE * dx:
        return {"stored": "bits"}, x
    return {"stored": "grid", "origin": [float(o) for o in origin], "step": step}, q


def _from_grid(q, origin, step, out=None):
    x = np.asarray(origin, dtype=np.float64) + q * step
    if out is None:
        return x.astype(np.float32)
    np.copyto(out, x, casting="same_kind")
    return out


def write_frame_zip(f, members, meta_array):
    """The frame zip into the open binary file ``f``: ``__meta__.npy`` then every member, stored."""
    with zipfile.ZipFile(f, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        with zf.open("__meta__.npy", "w") as m:
            np.lib.format.write_array(m, meta_array, allow_pickle=False)
        for member, data in members.items():
            zf.writestr(member, data)


# -- decoding -------------------------------------------------------------------------------------

def chunk_table(data, where, member):
    """[(offset, compressed bytes, uncompressed bytes)] of the Blosc2 chunks in the member bytes
    ``data``, from their headers alone; CacheError naming ``where`` when they do not tile it."""
    view, table, offset = memoryview(data), [], 0
    while offset < len(view):
        head = bytes(view[offset:offset + HEADER_BYTES])
        if len(head) < HEADER_BYTES:
            raise CacheError(f"{where}: {member}: truncated Blosc2 chunk header at byte {offset}")
        try:
            nbytes, cbytes, _ = blosc2.get_cbuffer_sizes(head)
        except (ValueError, RuntimeError) as e:
            raise CacheError(f"{where}: {member}: not a Blosc2 chunk at byte {offset} ({e})") from None
        if cbytes < HEADER_BYTES or offset + cbytes > len(view):
            raise CacheError(f"{where}: {member}: chunk at byte {offset} claims {cbytes} bytes, "
                             f"the member has {len(view) - offset} left")
        table.append((offset, int(cbytes), int(nbytes)))
        offset += cbytes
    return table


def decode_into(data, table, out, where, member):
    """Decompress the chunks ``table`` of the member bytes ``data`` into the contiguous ``out``."""
    dst = out.reshape(-1).view(np.uint8)
    if sum(t[2] for t in table) != dst.size:
        raise CacheError(f"{where}: {member}: {sum(t[2] for t in table)} bytes inside, "
                         f"{dst.size} expected for its dtype and the frame's count")
    view, pos = memoryview(data), 0
    for offset, cbytes, nbytes in table:
        if nbytes == 0:  # the one chunk of an empty frame
            continue
        try:
            blosc2.decompress2(view[offset:offset + cbytes], dst=dst[pos:pos + nbytes])
        except (ValueError, RuntimeError) as e:
            raise CacheError(f"{where}: {member}: corrupt compressed data ({e})") from None
        pos += nbytes
    return out


_KINDS = ("bits", "residual", "grid", "derived")


def _finite_number(value, positive=False):
    return (isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
            and (value > 0 or not positive))


def validate_encoding(encoding, specs, where):
    """Check a frame's ``__meta__.encoding`` against the manifest's attributes ``specs``.

    Returns it; CacheError naming ``where`` and the attribute when a record cannot be decoded.
    """
    if not isinstance(encoding, dict):
        raise CacheError(f"{where}: an object of attribute records, got {type(encoding).__name__}")
    for name, spec in specs.items():
        record = encoding.get(name)
        at = f"{where}.{name}"
        if spec is None:
            raise CacheError(f"{at}: not an attribute of this cache's manifest")
        if not isinstance(record, dict):
            raise CacheError(f"{at}: missing (every attribute of the manifest has a record)")
        kind = record.get("stored")
        if kind not in _KINDS:
            raise CacheError(f"{at}.stored: {kind!r}, one of {', '.join(_KINDS)}")
        if kind != "bits" and spec.dtype != "float32":
            raise CacheError(f"{at}.stored: {kind} is for float32 attributes, this one is {spec.dtype}")
        if kind in ("residual", "derived"):
            of = record.get("of")
            other = specs.get(of) if isinstance(of, str) else None
            if other is None or of == name or other.dtype != "float32" or other.components != spec.components:
                raise CacheError(f"{at}.of: {of!r} is not another float32 attribute of {spec.components} components")
            if (encoding.get(of) or {}).get("stored") != "bits":
                raise CacheError(f"{at}.of: {of!r} is not stored as bits itself")
            if not _finite_number(record.get("scale"), positive=True):
                raise CacheError(f"{at}.scale: {record.get('scale')!r}, a positive finite number")
        if kind == "grid":
            origin = record.get("origin")
            if (spec.components != 3 or not isinstance(origin, list) or len(origin) != 3
                    or not all(_finite_number(o) for o in origin)):
                raise CacheError(f"{at}.origin: {origin!r}, three finite numbers (of a 3-component attribute)")
            if not _finite_number(record.get("step"), positive=True):
                raise CacheError(f"{at}.step: {record.get('step')!r}, a positive finite number")
    return encoding


def precision_of(encoding):
    """"quantized" when any record of a frame's encoding rounded, gridded or derived, else "lossless"."""
    return "quantized" if any(r.get("stored") in ("grid", "derived") or "mantissa_bits" in r
                              for r in encoding.values()) else "lossless"


def storage_dtype(record, dtype):
    """The dtype the member's bytes are in: int32 for ``residual`` and ``grid``, else the attribute's."""
    return np.dtype(np.int32) if record.get("stored") in ("residual", "grid") else np.dtype(dtype)


def finish(record, stored, out, other):
    """Turn decoded member values ``stored`` into the attribute in ``out`` (``other(name)``: a sibling)."""
    kind = record.get("stored")
    if kind == "residual":
        predicted = _predicted(other(record["of"]), float(record["scale"]))
        np.add(predicted.view(np.int32), stored, out=out.view(np.int32))
    elif kind == "grid":
        _from_grid(stored, record["origin"], float(record["step"]), out)
    elif kind == "derived":
        np.copyto(out, _predicted(other(record["of"]), float(record["scale"])))
    return out
