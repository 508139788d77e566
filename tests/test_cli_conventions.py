"""One command line: every ``foamfx`` subcommand follows foamfx/cli/common.py.

The convention tests walk ``foamfx.cli.main.build_parser()``, so a command added
later is checked without editing this file; the behaviour tests run the real
commands on small synthetic caches (tests/conftest.py).
"""

import argparse
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from foamfx.cli import common as cli_common
from foamfx.cli.main import build_parser, main
from foamfx.inspect.report import attribute_stats

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "houdini_style_scenes" / "dam_break.toml"

#: Commands that start no numba work (so take no --threads) and that print no progress (no --quiet).
NO_THREADS = {"inspect", "scenes", "bench", "validate-export", "compile"}  # compile: numba compiles on one thread
NO_QUIET = {"inspect", "scenes", "bench"}


def _subparsers(parser):
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


COMMANDS = sorted(_subparsers(build_parser()))


def _reference_help(add, *args):
    """The help text cli_common's ``add`` gives, read back from a scratch parser."""
    scratch = argparse.ArgumentParser()
    add(scratch, *args)
    return scratch._actions[-1].help


def _actions(name):
    parser = _subparsers(build_parser())[name]
    return parser, {s: a for a in parser._actions for s in a.option_strings}, \
        [a for a in parser._actions if not a.option_strings]


def test_every_command_module_registered_a_command():
    assert {"sim", "foam", "export", "validate-export", "render", "inspect", "scenes", "validate",
            "bench"} <= set(COMMANDS)


@pytest.mark.parametrize("name", COMMANDS)
def test_command_follows_the_conventions(name):
    parser, options, positionals = _actions(name)
    assert callable(parser.get_default("func")), f"{name}: no func"
    assert parser.description or parser.format_help()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help and action.help.strip(), f"{name} {action.option_strings or action.dest}: no help text"
        for opt in action.option_strings:
            assert re.fullmatch(r"--[a-z][a-z0-9]*(-[a-z0-9]+)*|-h", opt), f"{name} {opt}: not --kebab-case"
    for action in positionals:  # what the command reads
        assert action.metavar and re.fullmatch(r"[A-Z][A-Z0-9_]*", action.metavar), \
            f"{name} {action.dest}: positional needs an upper-case metavar, has {action.metavar!r}"
        if action.dest == "dir":
            assert action.metavar == "DIR"
            assert "OUT/water" in action.help and "OUT/foam" in action.help, \
                f"{name} DIR: help must say that OUT/water and OUT/foam are accepted"
        if action.dest == "scene":
            assert action.metavar == "SCENE"
    assert "--frame" not in options, f"{name}: the option is --frames (a single frame is N)"
    if "--frames" in options:
        a = options["--frames"]
        assert a.metavar == "A:B" and a.help.endswith(cli_common.FRAMES_HELP), f"{name} --frames: {a.help!r}"
    if "--threads" in options:
        a = options["--threads"]
        assert a.help == _reference_help(cli_common.add_threads) and a.type is int and a.metavar == "N"
    else:
        assert name in NO_THREADS, f"{name}: a computing command takes --threads (cli_common.add_threads)"
    if "--quiet" in options:
        assert options["--quiet"].help == _reference_help(cli_common.add_quiet)
    else:
        assert name in NO_QUIET, f"{name}: a command that prints progress takes --quiet (cli_common.add_quiet)"
    if "--force" in options:
        suffix = _reference_help(cli_common.add_force, "X").split("X", 1)[1]
        assert options["--force"].help.startswith("discard ") and options["--force"].help.endswith(suffix)
    if "--out" in options:  # where it writes: a folder, or one named kind of file
        assert re.fullmatch(r"DIR|FILE\.[a-z]+", options["--out"].metavar or ""), f"{name} --out"


# --- behaviour -----------------------------------------------------------------------------------

def _run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(code, err, status=2):
    assert code == status, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("foamfx: error: "), err
    return lines[0]


def _sample_args(name, tmp_path, shot):
    """Arguments that make command ``name`` start: its positionals and required options."""
    parser, options, positionals = _actions(name)
    args = []
    for action in positionals:
        if action.choices:
            args.append(sorted(action.choices)[0])
        elif action.metavar == "SCENE":
            args.append(SCENE)
        elif action.metavar in ("DIR", "PATH"):
            args.append(shot)
        elif action.metavar == "SRC":  # import: a particle sequence (a folder is one)
            args.append(shot)
        else:
            raise AssertionError(f"{name}: add a sample value for positional {action.metavar}")
    for action in {id(a): a for a in options.values()}.values():
        if action.required:
            known = {"--out": tmp_path / "written", "--water": shot}
            flag = action.option_strings[0]
            assert flag in known, f"{name}: add a sample value for required option {flag}"
            args += [flag, known[flag]]
    return args


THREADED = [n for n in COMMANDS if "--threads" in _actions(n)[1]]


@pytest.mark.parametrize("name", THREADED)
def test_threads_out_of_range_is_one_line_exit_2(name, tmp_path, capsys, water_cache):
    out, _ = water_cache
    for bad in ("0", "100000"):
        code, _, err = _run(capsys, name, *_sample_args(name, tmp_path, out), "--threads", bad)
        assert "--threads: must be 1.." in _one_line(code, err) and f"got {bad}" in err
    assert not (tmp_path / "written").exists()


#: Commands that read a cache, as (name, arguments with DIR for the shot folder).
READERS = [("export", ["DIR"]), ("render", ["DIR", "--no-video"]), ("inspect", ["DIR"]),
           ("foam", [SCENE, "--water", "DIR", "--out", "WRITTEN"])]


@pytest.mark.parametrize("where", ["empty", "missing", "only_other_files"])
def test_no_cache_message_is_the_same_for_every_reading_command(where, tmp_path, capsys):
    shot = tmp_path / "shot"
    if where != "missing":
        shot.mkdir()
    if where == "only_other_files":
        (shot / "render").mkdir()
        (shot / "notes.txt").write_text("not a cache")
    messages = set()
    for name, template in READERS:
        args = [shot if a == "DIR" else tmp_path / "written" if a == "WRITTEN" else a for a in template]
        code, out, err = _run(capsys, name, *args)
        messages.add(_one_line(code, err))
        assert out == ""
    assert len(messages) == 1, messages
    message = messages.pop()
    assert message.startswith(f"foamfx: error: {shot}: ")
    if where == "missing":
        assert message.endswith("no such file or directory")
    else:
        assert "no foamfx cache here" in message and "water/" in message and "foam/" in message
    assert not (tmp_path / "written").exists()


def _tree(folder, under=("usd", "vdb")):
    """{relative path: bytes} of the files ``export`` wrote under ``folder``."""
    files = {}
    for sub in under:
        for p in sorted((folder / sub).rglob("*")):
            if p.is_file():
                files[str(p.relative_to(folder))] = p.read_bytes()
    return files


def test_export_of_out_water_and_out_foam_is_export_of_out(foam_cache, tmp_path, capsys):
    out, _, _ = foam_cache
    copies = {}
    for spelling in ("", "water", "foam"):
        shot = tmp_path / f"shot_{spelling or 'out'}"
        shutil.copytree(out, shot)
        code, _, err = _run(capsys, "export", shot / spelling if spelling else shot, "--quiet")
        assert code == 0, err
        assert not (shot / "water" / "usd").exists() and not (shot / "foam" / "usd").exists()
        copies[spelling] = _tree(shot)
    reference = copies[""]
    assert "usd/foamfx.usda" in reference and "vdb/foamfx.0003.vdb" in reference
    assert sorted(copies["water"]) == sorted(reference) == sorted(copies["foam"])
    for name in reference:
        if name.endswith(".usdc"):  # binary frame layers hold no paths: byte-identical
            assert copies["water"][name] == reference[name] == copies["foam"][name], name
    from pxr import Usd, UsdGeom

    for spelling in ("water", "foam"):  # the root stages resolve to the same foam points at frame 3
        stage = Usd.Stage.Open(str(tmp_path / f"shot_{spelling}" / "usd" / "foamfx.usda"))
        ref = Usd.Stage.Open(str(tmp_path / "shot_out" / "usd" / "foamfx.usda"))
        got, want = (np.asarray(UsdGeom.PointInstancer(s.GetPrimAtPath("/foamfx/foam")).GetPositionsAttr().Get(3))
                     for s in (stage, ref))
        assert got.shape == want.shape and got.shape[0] > 0 and np.array_equal(got, want)


def test_export_out_writes_elsewhere_and_reads_nothing_there(water_cache, tmp_path, capsys):
    out, _ = water_cache
    dest = tmp_path / "exported"
    code, _, err = _run(capsys, "export", out / "water", "--out", dest, "--usd", "--frames", "2:3", "--quiet")
    assert code == 0, err
    assert sorted(p.name for p in (dest / "usd" / "frames").iterdir()) == ["foamfx.0002.usdc", "foamfx.0003.usdc"]
    assert not (out / "usd").exists()
    code, stdout, err = _run(capsys, "validate-export", dest)
    assert code == 0, stdout + err


def test_inspect_frames_single_frame_and_range(foam_cache, capsys):
    out, water, foam = foam_cache

    def report(*extra):
        code, stdout, err = _run(capsys, "inspect", out, "--json", *extra)
        assert code == 0, err
        return json.loads(stdout)["caches"]

    one = report("--frames", "2")
    for kind, written in (("water", water), ("foam", foam)):
        c = one[kind]
        assert [p["frame"] for p in c["per_frame"]] == [2] and c["stats_frame"] == 2
        assert c["per_frame"][0]["count"] == len(written[2]["id"])
        assert c["stats"]["lifespan" if kind == "foam" else "omega"] == json.loads(json.dumps(
            attribute_stats(written[2]["lifespan" if kind == "foam" else "omega"].astype(np.float32))))
        assert c["frames"]["count"] == 3  # the cache's own range is reported whatever --frames says
    span = report("--frames", "2:3")
    assert [p["frame"] for p in span["foam"]["per_frame"]] == [2, 3] and span["foam"]["stats_frame"] == 3
    assert report("--frames", "2:") == span  # an open end: up to the last frame
    assert [p["frame"] for p in report("--frames", ":1")["water"]["per_frame"]] == [1]
    everything = report()
    assert [p["frame"] for p in everything["water"]["per_frame"]] == [1, 2, 3]
    assert everything["water"]["stats_frame"] == 3
    code, _, err = _run(capsys, "inspect", out, "--frames", "7:9")
    assert "--frames 7:9: no frames there (frames: 1..3)" in _one_line(code, err)
    code, _, err = _run(capsys, "inspect", out, "--frames", "3:1")
    assert "first frame 3 is after last frame 1" in _one_line(code, err)


def test_inspect_hist_takes_the_last_frame_of_the_range(foam_cache, tmp_path, capsys):
    out, _, foam = foam_cache
    code, stdout, err = _run(capsys, "inspect", out, "--hist", "lifespan", "--frames", "1:2", "--json",
                             "--out", tmp_path / "h.png")
    assert code == 0, err
    result = json.loads(stdout)
    assert result["frame"] == 2 and result["count"] == len(foam[2]["lifespan"])
    assert (tmp_path / "h.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim_frames_open_end_keeps_the_scenes():
    from foamfx.core.errors import SceneError
    from foamfx.solver.simulate import load_scene

    first, last = load_scene(SCENE, "tiny").model.scene.frames
    assert list(load_scene(SCENE, "tiny", (None, first + 2)).model.scene.frames) == [first, first + 2]
    assert list(load_scene(SCENE, "tiny", (first + 1, None)).model.scene.frames) == [first + 1, last]
    assert list(load_scene(SCENE, "tiny", (5, 5)).model.scene.frames) == [5, 5]
    with pytest.raises(SceneError, match="--frames: .*the last frame is before the first"):
        load_scene(SCENE, "tiny", (last + 1, None))


def test_render_writes_into_the_shot_without_out(water_cache, capsys):
    out, _ = water_cache
    code, _, err = _run(capsys, "render", out / "water", "--frames", "2", "--size", "48x32", "--no-video", "--quiet")
    assert code == 0, err
    assert (out / "render_water" / "frame_000002.png").is_file() and not (out / "render").exists()
    assert not list((out / "water").glob("*.png"))


def test_inspect_frames_on_usd_time_codes_and_refused_on_a_vdb(water_cache, tmp_path, capsys):
    out, written = water_cache
    assert _run(capsys, "export", out, "--usd", "--quiet")[0] == 0
    code, stdout, err = _run(capsys, "inspect", out / "usd" / "foamfx.usda", "--frames", "2:3", "--json")
    assert code == 0, err
    prim = json.loads(stdout)["prims"]["/foamfx/water"]
    assert [c["time"] for c in prim["counts"]] == [2.0, 3.0] and prim["stats_time"] == 3.0
    assert [c["count"] for c in prim["counts"]] == [len(written[2]["id"]), len(written[3]["id"])]
    code, _, err = _run(capsys, "inspect", out / "usd" / "foamfx.usda", "--frames", "9")
    assert "no frames there (frames: 1..3)" in _one_line(code, err)

    import pyopenvdb

    grid = pyopenvdb.FloatGrid()
    grid.name = "density"
    vdb_path = tmp_path / "one.vdb"
    pyopenvdb.write(str(vdb_path), grids=[grid])
    assert _run(capsys, "inspect", vdb_path)[0] == 0
    code, _, err = _run(capsys, "inspect", vdb_path, "--frames", "1")
    assert "--frames: a VDB file holds one frame" in _one_line(code, err)
