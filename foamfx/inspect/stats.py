"""Statistics of per-particle arrays and their text form, shared by the cache and foam reports."""

import numpy as np

PERCENTILES = (1, 5, 50, 95, 99)


def _number(x):
    x = float(x)
    return x if np.isfinite(x) else None


def attribute_stats(array: np.ndarray) -> dict:
    """Statistics of one per-particle array (n,) or (n, k) as a JSON-ready dict.

    Keys: dtype, count (particles), components, of ("value" or "magnitude"),
    finite (particles whose values are all finite), nan, inf (element counts),
    min, mean, max, p1, p5, p50, p95, p99 (numpy's linear percentiles, None
    when nothing is finite) and for vectors component_min / component_max.
    """
    a = np.asarray(array)
    if a.dtype.kind not in "biuf":
        return {"dtype": str(a.dtype), "count": int(a.shape[0]) if a.ndim else 1}
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim > 2:
        a = a.reshape(a.shape[0], -1)
    vector = a.ndim == 2
    out = {"dtype": str(a.dtype), "count": int(a.shape[0]), "components": int(a.shape[1]) if vector else 1,
           "of": "magnitude" if vector else "value"}
    data = a.astype(np.float64)
    out["nan"] = int(np.isnan(data).sum())
    out["inf"] = int(np.isinf(data).sum())
    finite = np.isfinite(data).all(axis=1) if vector else np.isfinite(data)
    rows = data[finite]
    values = np.sqrt(np.einsum("ij,ij->i", rows, rows)) if vector else rows
    out["finite"] = int(values.size)
    empty = values.size == 0
    out["min"] = None if empty else _number(values.min())
    out["mean"] = None if empty else _number(values.mean())
    out["max"] = None if empty else _number(values.max())
    pct = [None] * len(PERCENTILES) if empty else [_number(p) for p in np.percentile(values, PERCENTILES)]
    out.update({f"p{q}": p for q, p in zip(PERCENTILES, pct)})
    if vector:
        out["component_min"] = [None] * a.shape[1] if empty else [_number(x) for x in rows.min(axis=0)]
        out["component_max"] = [None] * a.shape[1] if empty else [_number(x) for x in rows.max(axis=0)]
    return out


def fmt(v):
    """A statistic as table text: ``-`` for None, integers without a decimal point, else 4 digits."""
    if v is None:
        return "-"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return f"{v:.4g}" if isinstance(v, float) else str(v)
