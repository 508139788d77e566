"""The foam part of ``foamfx inspect``: what a foam cache's particles are doing.

:func:`foam_report` is what ``inspect_cache(...)["caches"]["foam"]["foam"]``
holds (counts and lifespan / age / opacity summaries per foam type, how much
foam is fading, birth frames and criteria, births per frame, the water cache
it came from); :func:`foam_lines` is its text. :func:`usd_type_counts` splits
a USD foam prim's points by ``primvars:foamType``. See docs/inspecting.md.
"""

import numpy as np

from foamfx.io import cache as cache_io
from foamfx.inspect.stats import attribute_stats, fmt as _fmt


def _foam_summary(values):
    """min, mean, p50, max of a scalar array (None when empty)."""
    s = attribute_stats(values)
    return {k: s.get(k) for k in ("count", "min", "mean", "p50", "max")}


def foam_report(c, frames, stats_frame):
    """Foam-specific facts of a foam cache, at ``stats_frame`` unless said otherwise.

    ``types``: per foam type, the count and the lifespan / age / opacity
    summaries (min, mean, p50, max); ``opacity``: how many particles are
    invisible (0), fading (between) or opaque (1), and how many lie outside
    [0, 1]; ``birth``: the range of birth frames, how many were born in this
    frame, counts per birth criterion, and births per frame over ``frames``
    (particles whose ``birth_frame`` is that frame); ``other_types``:
    particles whose ``foam_type`` FOAM_TYPES does not name; ``water``: the
    water cache the foam was computed from (manifest). Attributes a cache
    lacks are left out.
    """
    out = {"frame": stats_frame, "water": c.manifest.get("water")}
    if stats_frame is None:
        return out
    fr = c[stats_frame]
    has = lambda name: name in c.attributes  # noqa: E731
    n = fr.count
    types = np.asarray(fr["foam_type"]).astype(np.int64) if has("foam_type") else np.zeros(n, np.int64)
    by_type = {}
    for name, value in cache_io.FOAM_TYPES.items():
        mask = types == value
        entry = {"count": int(mask.sum())}
        for attr in ("lifespan", "age", "opacity"):
            if has(attr):
                entry[attr] = _foam_summary(np.asarray(fr[attr])[mask])
        by_type[name] = entry
    out["types"] = by_type
    out["other_types"] = int((~np.isin(types, list(cache_io.FOAM_TYPES.values()))).sum())
    if has("opacity"):
        o = np.asarray(fr["opacity"], dtype=np.float64)
        out["opacity"] = {"invisible": int((o == 0).sum()), "fading": int(((o > 0) & (o < 1)).sum()),
                          "opaque": int((o == 1).sum()), "outside_0_1": int((~((o >= 0) & (o <= 1))).sum())}
    if has("birth_frame"):
        born = np.asarray(fr["birth_frame"]).astype(np.int64)
        birth = {"first": int(born.min()) if n else None, "last": int(born.max()) if n else None,
                 "this_frame": int((born == stats_frame).sum()), "after_frame": int((born > stats_frame).sum())}
        if has("birth_criterion"):
            crit = np.asarray(fr["birth_criterion"]).astype(np.int64)
            birth["by_criterion"] = {name: int((crit == v).sum()) for name, v in cache_io.BIRTH_CRITERIA.items()}
            birth["by_criterion"]["other"] = int((~np.isin(crit, list(cache_io.BIRTH_CRITERIA.values()))).sum())
        birth["per_frame"] = [{"frame": f, "born": int((np.asarray(c[f]["birth_frame"]) == f).sum())}
                              for f in frames]
        out["birth"] = birth
    return out


def foam_lines(foam):
    """The text of a :func:`foam_report`."""
    lines = []
    if foam.get("water"):
        w = foam["water"]
        lines.append(f"  computed from water cache {w.get('path')} (fingerprint {w.get('fingerprint')})")
    if "types" not in foam:
        return lines
    lines.append(f"  foam at frame {foam['frame']}:")
    cols = [(attr, k) for attr in ("lifespan", "age", "opacity") for k in ("mean", "p50", "max")
            if any(attr in t for t in foam["types"].values())]
    table = [["type", "count"] + [f"{attr} {k}" for attr, k in cols]]
    for name, t in foam["types"].items():
        table.append([name, str(t["count"])] + [_fmt(t[attr][k]) if attr in t else "-" for attr, k in cols])
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]))]
    lines += ["    " + "  ".join(x.ljust(w) if i == 0 else x.rjust(w) for i, (x, w) in enumerate(zip(r, widths)))
              for r in table]
    if foam["other_types"]:
        lines.append(f"    {foam['other_types']} particles of an unknown foam_type")
    if "opacity" in foam:
        o = foam["opacity"]
        lines.append(f"    opacity: {o['invisible']} invisible (0), {o['fading']} fading, {o['opaque']} opaque (1)"
                     + (f", {o['outside_0_1']} outside [0, 1]" if o["outside_0_1"] else ""))
    if "birth" in foam:
        b = foam["birth"]
        text = (f"    born in frames {b['first']}..{b['last']}, {b['this_frame']} in frame {foam['frame']}"
                + (f", {b['after_frame']} after it (inconsistent)" if b["after_frame"] else ""))
        if "by_criterion" in b:
            text += "; by criterion: " + ", ".join(f"{k} {v}" for k, v in b["by_criterion"].items()
                                                   if v or k != "other")
        lines.append(text)
        per = b["per_frame"]
        shown = per if len(per) <= 12 else per[:6] + [None] + per[-5:]
        lines.append("    births per frame: " + ", ".join("..." if p is None else f"{p['frame']}: {p['born']}"
                                                          for p in shown))
    return lines


def usd_type_counts(arrays):
    """``{type name: count}`` from the ``foamType`` primvar of a USD point prim's arrays (None without one)."""
    if "foamType" not in arrays:
        return None
    types = np.asarray(arrays["foamType"][2]).astype(np.int64)
    counts = {name: int((types == v).sum()) for name, v in cache_io.FOAM_TYPES.items()}
    counts["other"] = int((~np.isin(types, list(cache_io.FOAM_TYPES.values()))).sum())
    return counts
