"""Foam wedges: one foam pass per combination of settings over one water cache, rendered and compared.

``foamfx wedge SCENE --water DIR --set foam.motion.alpha=0,5,10 --set foam.birth.gamma=1e-4,3e-4 --out OUT``
writes::

    OUT/NN_alpha=0_gamma=0.0001/foam/     a foam pass (its manifest holds its parameters)
    OUT/NN_.../render/                     its preview PNGs (and MP4, contact sheet)
    OUT/comparison_sheet.png               one labelled panel per wedge at one frame
    OUT/comparison.mp4                     the same grid, every frame
    OUT/wedges.json, OUT/wedges.csv        each wedge's settings and diagnostics

Each foam pass is sequential in time but the passes are independent: with a
Dask client they run as one task each, then their frames render as tasks.
The diagnostics are read from each foam manifest's ``diagnostics`` table.
"""

import csv
import io
import itertools
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from foamfx.io.atomic import atomic_open, remove_stale_temporaries, write_text
from foamfx.core.errors import SceneError

SHEET_NAME = "comparison_sheet.png"
VIDEO_NAME = "comparison.mp4"
TABLE_JSON = "wedges.json"
TABLE_CSV = "wedges.csv"
GAP = 4  # pixels between panels


@dataclass
class Wedge:
    """One combination: ``settings`` {full foam key: TOML text}, its folder ``out`` and label."""

    index: int
    settings: dict
    label: str
    scene: Path
    water: Path
    out: Path
    preset: str = None
    frames: tuple = None
    base_sets: list = field(default_factory=list)

    @property
    def name(self):
        return self.out.name

    @property
    def foam_dir(self):
        return self.out / "foam"

    @property
    def render_dir(self):
        return self.out / "render"

    def sets(self):
        return list(self.base_sets) + [f"{k}={v}" for k, v in self.settings.items()]


def split_values(text):
    """``"0,5,10"`` -> ["0", "5", "10"]; commas inside [...] or quotes stay (``[80,60],[160,120]``)."""
    values, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            values.append(text[start:i].strip())
            start = i + 1
    values.append(text[start:].strip())
    return values


def resolve_key(key, where):
    """The full ``foam.*`` path of ``key``: as given when it exists, or the one section holding its last part.

    ``foam.alpha`` -> ``foam.motion.alpha`` (the only ``alpha``); an unknown
    or ambiguous name is a SceneError listing the candidates.
    """
    from foamfx.scene.foam import FoamSection

    parts = key.split(".")
    if parts[0] != "foam" or len(parts) < 2:
        raise SceneError(f"{where}: {key}: only foam.* keys can be wedged")
    model = FoamSection
    for part in parts[1:]:
        info = model.model_fields.get(part)
        if info is None:
            break
        sub = info.annotation
        model = sub if isinstance(sub, type) and hasattr(sub, "model_fields") else None
        if model is None and part != parts[-1]:
            break
    else:
        return key
    leaf = parts[-1]
    found = [f"foam.{leaf}"] if leaf in FoamSection.model_fields else []
    for section, info in FoamSection.model_fields.items():
        sub = info.annotation
        if isinstance(sub, type) and hasattr(sub, "model_fields") and leaf in sub.model_fields:
            found.append(f"foam.{section}.{leaf}")
    if len(found) == 1:
        return found[0]
    hint = f" (did you mean {' or '.join(found)}?)" if found else ""
    raise SceneError(f"{where}: {key}: no such foam key{hint}")


def parse_wedge_sets(texts):
    """``["foam.motion.alpha=0,5", ...]`` -> [(full key, [value texts])], in the order given."""
    axes = []
    for text in texts:
        key, sep, values = str(text).partition("=")
        where = f"--set {text}"
        if not sep or not key.strip() or not values.strip():
            raise SceneError(f"{where}: expected KEY=V1,V2,..., e.g. foam.motion.alpha=0,5,10")
        key = resolve_key(key.strip(), where)
        if any(key == k for k, _ in axes):
            raise SceneError(f"{where}: {key} is set twice")
        values = split_values(values)
        if any(not v for v in values):
            raise SceneError(f"{where}: an empty value")
        axes.append((key, values))
    if not axes:
        raise SceneError("--set: give at least one KEY=V1,V2,... to wedge")
    return axes


def _labels(keys):
    """Short names of ``keys`` for labels: the last part, or more where last parts collide."""
    short = {}
    for key in keys:
        parts = key.split(".")
        n = 1
        while sum(k.split(".")[-n:] == parts[-n:] for k in keys) > 1:
            n += 1
        short[key] = ".".join(parts[-n:])
    return short


def plan_wedges(scene, water, out, sets, *, preset=None, frames=None, base_sets=()):
    """The wedges of every combination of ``sets`` (product, first key slowest), each checked.

    Every combination is validated through the scene schema (foamfx.foam.settings)
    before any pass starts, so a bad value stops the run with one line.
    """
    from foamfx.foam.settings import load_settings

    axes = parse_wedge_sets(sets)
    short = _labels([k for k, _ in axes])
    out = Path(out).resolve()
    wedges = []
    for i, combo in enumerate(itertools.product(*[values for _, values in axes])):
        settings = {key: value for (key, _), value in zip(axes, combo)}
        label = " ".join(f"{short[k]}={v}" for k, v in settings.items())
        folder = f"{i:02d}_" + "_".join(f"{short[k]}={v}" for k, v in settings.items())
        folder = "".join(c if c.isalnum() or c in "._=-+" else "-" for c in folder)
        wedge = Wedge(i, settings, label, Path(scene).resolve(), Path(water).resolve(), out / folder, preset,
                      frames, list(base_sets))
        load_settings(wedge.scene, preset, wedge.sets())
        wedges.append(wedge)
    return wedges


def run_wedge_foam(wedge, force=False):
    """Run (or resume) the foam pass of ``wedge``; returns the manifest's diagnostics table."""
    from foamfx.foam.foam_pass import run_foam

    summary = run_foam(wedge.scene, wedge.water, wedge.out, preset=wedge.preset, sets=wedge.sets(),
                       frames=wedge.frames, force=force, quiet=True)
    return summary["diagnostics"]


def _mean(values):
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(values)) if values else None


def wedge_row(wedge):
    """Settings and diagnostics of one wedge from its foam manifest (foam count, clumping, rotational energy)."""
    manifest = json.loads((wedge.foam_dir / "manifest.json").read_text())
    table = manifest.get("diagnostics") or {}
    rows = [table[k] for k in sorted(table, key=int)]
    last = rows[-1] if rows else {}
    return {
        "wedge": wedge.name, "label": wedge.label, "settings": dict(wedge.settings),
        "foam_dir": str(wedge.foam_dir), "frames": [int(k) for k in sorted(table, key=int)],
        "foam_count_final": last.get("count"), "foam_count_peak": max((r["count"] for r in rows), default=None),
        "clumping_screen_mean": _mean([r.get("clumping_screen") for r in rows]),
        "clumping_3d_mean": _mean([r.get("clumping_3d") for r in rows]),
        "rotational_energy_final_J": last.get("rotational_energy_J"),
        "rotational_energy_mean_J": _mean([r.get("rotational_energy_J") for r in rows]),
    }


CSV_COLUMNS = ["wedge", "label", "foam_count_final", "foam_count_peak", "clumping_screen_mean",
               "clumping_3d_mean", "rotational_energy_final_J", "rotational_energy_mean_J"]


def write_table(out, rows, extra):
    """``wedges.json`` (everything) and ``wedges.csv`` (one row per wedge, a column per wedged key)."""
    out = Path(out)
    write_text(out / TABLE_JSON, json.dumps({**extra, "wedges": rows}, indent=2) + "\n")
    keys = list(rows[0]["settings"]) if rows else []
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(CSV_COLUMNS[:2] + keys + CSV_COLUMNS[2:])
    for r in rows:
        writer.writerow([r["wedge"], r["label"]] + [r["settings"][k] for k in keys]
                        + ["" if r[c] is None else r[c] for c in CSV_COLUMNS[2:]])
    with atomic_open(out / TABLE_CSV, "w") as f:
        f.write(buf.getvalue())


def grid_layout(count, width, height, gap=GAP):
    """(sheet width, sheet height, [(x, y) of each panel]) of ``count`` panels in a near-square grid."""
    columns = math.ceil(math.sqrt(count))
    rows = math.ceil(count / columns)
    origins = [(gap + (i % columns) * (width + gap), gap + (i // columns) * (height + gap)) for i in range(count)]
    return columns * (width + gap) + gap, rows * (height + gap) + gap, origins


def grid_image(panels, labels, gap=GAP):
    """Equally sized uint8 panels in a grid on a dark background, each with its label drawn on it."""
    from foamfx.render import output

    h, w = panels[0].shape[:2]
    sheet_w, sheet_h, origins = grid_layout(len(panels), w, h, gap)
    sheet = np.full((sheet_h, sheet_w, 3), 24, np.uint8)
    for (x, y), panel, label in zip(origins, panels, labels):
        sheet[y:y + h, x:x + w] = output.draw_label(panel, label)
    return sheet


def write_comparison(out, wedges, plans, sheet_frame, video=True, fps=24.0):
    """The labelled comparison sheet at ``sheet_frame`` and the MP4 grid of every frame."""
    from foamfx.render import output
    from foamfx.render.job import read_png

    out = Path(out)
    labels = [w.label for w in wedges]
    panels = [read_png(p.png(sheet_frame)) for p in plans]
    output.write_png(out / SHEET_NAME, grid_image(panels, labels))
    if video:
        with output.VideoWriter(out / VIDEO_NAME, fps) as writer:
            for f in plans[0].frames:
                writer.append(grid_image([read_png(p.png(f)) for p in plans], labels))


def run_wedges(scene, water, out, sets, *, preset=None, frames=None, base_sets=(), force=False, quiet=False,
               client=None, sheet_frame=None, video=True, **render_options):
    """Foam pass, render and comparison of every wedge (module docstring); returns the table's rows.

    ``render_options`` go to :func:`foamfx.render.job.plan_render` (size,
    camera, color_by, ...). With ``client`` the passes run as Dask tasks, then
    every frame of every wedge renders as a task.
    """
    from foamfx.core.errors import FoamfxError
    from foamfx.core.frames import parse_frames
    from foamfx.render import job

    span = frames if isinstance(frames, tuple) or frames is None else parse_frames(frames)
    wedges = plan_wedges(scene, water, out, sets, preset=preset, frames=span, base_sets=base_sets)
    Path(out).mkdir(parents=True, exist_ok=True)
    names = [f"wedge {w.name}" for w in wedges]
    if client is None:
        from tqdm import tqdm

        for w in tqdm(wedges, desc="foam", unit="wedge", file=sys.stderr, disable=quiet):
            run_wedge_foam(w, force)
    else:
        from foamfx.farm.stage import run_stage

        run_stage(client, "foam", run_wedge_foam, [(w, force) for w in wedges], names, quiet=quiet)

    # each wedge's own PNGs and contact sheet; the one MP4 is the comparison grid
    plans = [job.plan_render(w.out, w.render_dir, frames=span, video=False, **render_options) for w in wedges]
    todo = [(p, f) for p in plans for f in job.start_render(p, force)]
    which = {id(p): w for p, w in zip(plans, wedges)}
    if client is None:
        from tqdm import tqdm

        for p, f in tqdm(todo, desc="render", unit="frame", file=sys.stderr, disable=quiet):
            job.render_frame(p, f)
    else:
        run_stage(client, "render", job.render_frame, todo,
                  [f"wedge {which[id(p)].name} frame {f}" for p, f in todo], quiet=quiet)
        for p in plans:
            remove_stale_temporaries(p.out)  # left by writers on workers that were lost
    for p in plans:
        job.finish_render(p)

    frames_done = plans[0].frames
    if sheet_frame is None:
        sheet_frame = frames_done[-1]
    if sheet_frame not in frames_done:
        raise FoamfxError(f"--sheet-frame: {sheet_frame} is not a rendered frame ({frames_done[0]}..{frames_done[-1]})")
    write_comparison(out, wedges, plans, sheet_frame, video, plans[0].fps)
    rows = [wedge_row(w) for w in wedges]
    h, w_px = plans[0].options["height"], plans[0].options["width"]
    for row, plan, (x, y) in zip(rows, plans, grid_layout(len(wedges), w_px, h)[2]):
        row["render_dir"] = str(plan.out)
        row["panel"] = [x, y, w_px, h]  # where its panel is on the sheet (and in each MP4 frame)
    write_table(out, rows, {"scene": str(Path(scene).resolve()), "water": str(Path(water).resolve()),
                            "sheet": SHEET_NAME, "sheet_frame": sheet_frame, "video": VIDEO_NAME if video else None,
                            "axes": {k: v for k, v in parse_wedge_sets(sets)}})
    return rows
