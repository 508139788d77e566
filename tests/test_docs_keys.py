"""The reference docs cannot drift from the code.

docs/paper_parameters.md and docs/attributes.md name scene keys, defaults,
cache attributes, USD properties and VDB grids. Every scene key is resolved
through the pydantic scene models, every default stated for a single key is
compared with the model's, and the attribute tables are compared with the
cache schemas and with a real export (USD properties read back from the
written frame layer, grid names from the written .vdb).
"""

import re
import tomllib
import typing
from pathlib import Path

import numpy as np
import pytest
from pydantic import BaseModel

from foamfx.io.cache import FOAM_ATTRIBUTES, WATER_ATTRIBUTES
from foamfx.scene.model import Scene

DOCS = Path(__file__).resolve().parent.parent / "docs"
KEY_DOCS = ["paper_parameters.md", "attributes.md"]
#: A dotted scene key at the start of a `code span` (`foam.birth.gamma`, `solver.min_substeps = 7`).
KEY = re.compile(r"`([a-z_]+(?:\.[a-z_]+)+)")


def _models(annotation):
    """The pydantic models inside a field annotation (Optional, list, unions, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


def resolve(path, model=Scene):
    """The pydantic FieldInfo of the dotted scene key ``path``; KeyError naming the missing part."""
    *parents, last = path.split(".")
    candidates = [model]
    for part in parents:
        candidates = [m for c in candidates if part in c.model_fields for m in _models(c.model_fields[part].annotation)]
        if not candidates:
            raise KeyError(f"{path}: no table {part!r}")
    for c in candidates:
        if last in c.model_fields:
            return c.model_fields[last]
    raise KeyError(f"{path}: no key {last!r}")


def scene_keys(text):
    """The scene keys named in ``text``, in order of first appearance."""
    return list(dict.fromkeys(k for k in KEY.findall(text) if k.split(".")[0] in Scene.model_fields))


def tables(text):
    """Every markdown table of ``text`` as (header cells, [row cells])."""
    out, rows = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            out.append((rows[0], [r for r in rows[2:]]))
            rows = []
    return out


@pytest.mark.parametrize("doc", KEY_DOCS)
def test_every_scene_key_named_in_the_doc_exists(doc):
    keys = scene_keys((DOCS / doc).read_text())
    assert len(keys) >= (30 if doc == "paper_parameters.md" else 3), keys
    missing = []
    for key in keys:
        try:
            resolve(key)
        except KeyError as e:
            missing.append(str(e))
    assert not missing, missing


def test_resolve_refuses_keys_that_do_not_exist():
    assert resolve("foam.birth.gamma").default == 4.0
    assert resolve("colliders.solid.file").is_required()
    for bad in ("foam.birth.gama", "foam.brith.gamma", "solver.pressure.nope", "cameras.lens"):
        with pytest.raises(KeyError):
            resolve(bad)


def _value(text):
    """A default as written in the doc (`"scaled"`, [400, 300], 1e5, false, 0 (off)), or None if not a value."""
    text = re.sub(r"\s*\(.*\)\s*$", "", text.strip().strip("`"))
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return None


def test_defaults_in_paper_parameters_are_the_models():
    checked = 0
    for header, rows in tables((DOCS / "paper_parameters.md").read_text()):
        key_col = next((i for i, h in enumerate(header) if "key" in h), None)
        default_col = next((i for i, h in enumerate(header) if "default" in h), None)
        if key_col is None or default_col is None:
            continue
        for row in rows:
            keys = scene_keys(row[key_col])
            values = [_value(v) for v in row[default_col].split(", ")] if len(keys) > 1 else [_value(row[default_col])]
            if len(keys) != len(values):
                continue  # a cell that describes rather than lists (e.g. "calibrated")
            for key, value in zip(keys, values):
                if value is None:
                    continue
                default = resolve(key).default
                assert default == pytest.approx(value) if isinstance(value, float) else default == value, \
                    f"{key}: docs say {value!r}, the model's default is {default!r}"
                checked += 1
    assert checked >= 25


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory):
    """Frame 2 of a synthetic water + foam shot exported as USD (with --points) and VDB."""
    from conftest import write_synthetic_cache

    from exporters.pipeline import export

    out = tmp_path_factory.mktemp("docs") / "out"
    written = {"water": write_synthetic_cache(out / "water", "water"),
               "foam": write_synthetic_cache(out / "foam", "foam", count=300, seed=1)}
    export(out, usd=True, vdb=True, points=True, frames="2", quiet=True)
    return out, written


def _attribute_rows(kind):
    text = (DOCS / "attributes.md").read_text()
    section = text.split(f"## {kind.capitalize()} (")[1].split("\n## ")[0]
    (header, rows), = tables(section)
    assert header == ["cache", "dtype", "n", "unit", "USD", "VDB", "meaning"]
    return {r[0].strip("`"): r for r in rows}


@pytest.mark.parametrize("kind, schema", [("water", WATER_ATTRIBUTES), ("foam", FOAM_ATTRIBUTES)])
def test_attribute_tables_match_the_cache_schema_and_a_real_export(kind, schema, export_dir):
    from pxr import Usd, UsdGeom
    import pyopenvdb

    from exporters.usd import SCHEMA_ATTRIBUTES, primvar_name

    out, written = export_dir
    rows = _attribute_rows(kind)
    assert list(rows) == list(schema), "the table lists exactly the schema's attributes, in its order"
    stage = Usd.Stage.Open(str(out / "usd" / "frames" / "foamfx.0002.usdc"))
    prims = [stage.GetPrimAtPath(f"/foamfx/{kind}"), stage.GetPrimAtPath(f"/foamfx/{kind}Points")]
    assert all(p.IsValid() for p in prims)
    grids = {g.name for g in pyopenvdb.readAllGridMetadata(str(out / "vdb" / "foamfx.0002.vdb"))}
    cache = written[kind][2]
    for name, (_, dtype, n, unit, usd, vdb, meaning) in rows.items():
        a = schema[name]
        assert (dtype, int(n), "" if unit == "–" else unit) == (a.dtype, a.components, a.units), name
        assert meaning
        props = re.findall(r"`([A-Za-z:]+)`", usd)
        assert props, name
        if name not in SCHEMA_ATTRIBUTES:
            assert props[0] == f"primvars:{primvar_name(name)}", name
        for prop in props:
            holders = [p for p in prims if p.HasAttribute(prop)]
            assert holders, f"{name}: no {prop} on the exported {kind} prims"
            value = np.asarray(holders[0].GetAttribute(prop).Get(2.0))
            expected = cache[name]
            if prop == "angularVelocities":
                expected = np.degrees(expected)
            np.testing.assert_allclose(value, expected.astype(value.dtype), rtol=1e-5, err_msg=f"{name} -> {prop}")
        for grid in re.findall(r"`([a-z_]+)`", vdb):
            assert grid in grids, f"{name}: no grid {grid!r} in the exported .vdb ({sorted(grids)})"
    assert UsdGeom.PointInstancer(prims[0])  # the table's first column is the instancer


def test_grid_table_lists_every_exported_grid(export_dir):
    import pyopenvdb

    out, _ = export_dir
    text = (DOCS / "attributes.md").read_text().split("## Grids")[1].split("\n## ")[0]
    (header, rows), = tables(text)
    documented = {r[0].strip("`") for r in rows}
    written = {g.name for g in pyopenvdb.readAllGridMetadata(str(out / "vdb" / "foamfx.0002.vdb"))}
    assert documented == written


def test_scene_format_lists_every_camera_key_near_and_far_included():
    """docs/scene_format.md's [[cameras]] table names exactly the Camera model's keys (near/far among them)."""
    from foamfx.scene.model import Camera

    section = (DOCS / "scene_format.md").read_text().split("## [[cameras]]")[1].split("\n## ")[0]
    (header, rows), = tables(section)
    documented = {k for r in rows for k in re.findall(r"`([a-z_]+)`", r[0])}
    assert documented == set(Camera.model_fields)
    assert resolve("cameras.near").default == 0.01 and resolve("cameras.far").default == 1.0e4


def test_every_doc_the_readme_lists_exists():
    readme = (DOCS.parent / "README.md").read_text()
    listed = set(re.findall(r"`(docs/[a-z_]+\.md)`", readme))
    assert {"docs/quickstart.md", "docs/attributes.md", "docs/dcc.md", "docs/paper_parameters.md"} <= listed
    assert all((DOCS.parent / p).is_file() for p in listed), sorted(p for p in listed if not (DOCS.parent / p).exists())
