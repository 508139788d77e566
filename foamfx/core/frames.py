"""Frame ranges on the command line: ``--frames A:B`` for every command.

One grammar everywhere: ``"A:B"`` (inclusive), ``"A:"`` (from A on), ``":B"``
(up to B) and ``"A"`` (that frame alone), whole numbers from 0 to 999999 (the
six digits of a cache file name, frame_NNNNNN.npz).
"""

import re

from foamfx.core.errors import FoamfxError
from foamfx.core.models import MAX_FRAME

_RANGE = re.compile(r"\s*(-?\d+)?\s*(:)?\s*(-?\d+)?\s*")


def parse_frames(text):
    """``text`` -> (first, last), either None for an open end; None for no text."""
    if text is None:
        return None
    m = _RANGE.fullmatch(str(text))
    if not m or (m.group(1) is None and m.group(3) is None):
        raise FoamfxError(f"--frames: {text!r} is not A:B, A:, :B or A (whole frame numbers)")
    first = int(m.group(1)) if m.group(1) is not None else None
    last = int(m.group(3)) if m.group(3) is not None else None
    if m.group(2) is None:
        last = first
    for n in (first, last):
        if n is not None and not 0 <= n <= MAX_FRAME:
            raise FoamfxError(f"--frames: {text!r}: frame {n} is outside 0..{MAX_FRAME}")
    if first is not None and last is not None and first > last:
        raise FoamfxError(f"--frames: {text!r}: first frame {first} is after last frame {last}")
    return first, last


def select_frames(frames, span, within=None):
    """The frame numbers of ``frames`` inside ``span`` from :func:`parse_frames` (None = all).

    ``within``: a name for messages (a source file or folder); given, a span
    reaching outside ``frames`` is an error rather than clipped.
    """
    frames = list(frames)
    if within is not None and frames:
        first, last = frames[0], frames[-1]
        a = first if span is None or span[0] is None else span[0]
        b = last if span is None or span[1] is None else span[1]
        if a < first or b > last or a > b:
            raise FoamfxError(f"--frames: {a}:{b} outside {within}'s frames {first}..{last}")
    if span is None:
        return frames
    first, last = span
    return [f for f in frames if (first is None or f >= first) and (last is None or f <= last)]
