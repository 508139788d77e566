"""A full disk during VDB export: no file under a final name that does not read back; reruns redo short files.

The disk is a real small tmpfs mounted over ``DIR/vdb`` in a private mount
namespace (``unshare -rm``) where the machine allows it; elsewhere the
export runs under RLIMIT_FSIZE, which makes the kernel refuse writes past a
size the same way (EFBIG instead of ENOSPC). Either way pyopenvdb's
``write`` returns normally with the file cut short, which is what the
export must notice.
"""

import json
import shutil
import subprocess
import sys
import textwrap

import pyopenvdb as vdb
import pytest

from conftest import write_synthetic_cache
from exporters.filecheck import vdb_problem
from exporters.layout import vdb_frame_path
from exporters.pipeline import export
from exporters.checks import validate_export
from helpers import ROOT

FRAMES = (1, 2, 3, 4)
#: Bytes of a .vdb header up to the end of its UUID (magic, versions, offsets flag, 36-character UUID).
UUID_END = 8 + 4 + 8 + 1 + 36

#: Runs inside the full disk: export, then report what lies in DIR/vdb (which vanishes with the namespace).
REPORT = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    import pyopenvdb as vdb
    from foamfx.cli.main import main
    from exporters.filecheck import vdb_problem
    status = main(["export", sys.argv[1], "--vdb", "--quiet"])
    files = {}
    for p in sorted(Path(sys.argv[1], "vdb").iterdir()):
        entry = {"size": p.stat().st_size, "problem": vdb_problem(p)}
        if entry["problem"] is None:
            entry["grids"] = {g.name: int(vdb.read(str(p), g.name).activeVoxelCount())
                              for g in vdb.readAllGridMetadata(str(p))}
        files[p.name] = entry
    print(json.dumps({"status": status, "files": files}))
""")


def shot(tmp_path):
    out = tmp_path / "shot"
    write_synthetic_cache(out / "water", "water", frames=FRAMES, count=3000)
    return out


def file_sizes(tmp_path):
    """Sizes of the VDB files of a whole export of the same shot (on an ordinary disk)."""
    out = shot(tmp_path / "reference")
    export(out, usd=False, vdb=True)
    return [vdb_frame_path(out, f).stat().st_size for f in FRAMES]


def can_mount_tmpfs(tmp_path):
    probe = tmp_path / "probe"
    probe.mkdir()
    if shutil.which("unshare") is None:
        return False
    run = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {probe}"],
                         capture_output=True)
    return run.returncode == 0


def export_on_a_full_disk(tmp_path, out, capacity):
    """Export ``out`` with only ``capacity`` bytes for DIR/vdb; (report dict, stderr)."""
    (out / "vdb").mkdir()
    script = tmp_path / "report.py"
    script.write_text(REPORT)
    if can_mount_tmpfs(tmp_path):
        command = ["unshare", "-rm", "sh", "-c",
                   f'mount -t tmpfs -o size={capacity} tmpfs "$1" && exec "$2" "$3" "$4"', "sh",
                   str(out / "vdb"), sys.executable, str(script), str(out)]
        limit = None
    else:  # no mount namespace here: the kernel refuses bytes past ``capacity`` in any one file
        capacity = capacity // 5  # below every file: the first frame is cut short
        command = [sys.executable, "-c", "import resource, runpy, signal, sys; "
                   "signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
                   f"resource.setrlimit(resource.RLIMIT_FSIZE, ({capacity}, {capacity})); "
                   "sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')",
                   str(script), str(out)]
        limit = capacity
    run = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert run.stdout.strip(), run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1]), run.stderr, limit


def test_full_disk_leaves_only_whole_vdb_files_and_says_so_in_one_line(tmp_path):
    sizes = file_sizes(tmp_path)
    assert min(sizes) > 16384
    capacity = (sizes[0] + sizes[1] + sizes[2] // 2) // 4096 * 4096  # room for two frames and a half
    report, err, limit = export_on_a_full_disk(tmp_path, shot(tmp_path), capacity)
    assert report["status"] == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    failed = vdb_frame_path(tmp_path / "shot", 3 if limit is None else 1)
    assert str(failed) in lines[0] and ("not whole" in lines[0] or "cannot write" in lines[0]), lines[0]
    files = report["files"]
    assert not [name for name in files if name.startswith(".")], files  # no temporary left
    finished = sorted(name for name in files if name.endswith(".vdb"))
    # the tmpfs holds two frames and fails the third; the per-file limit is below every file
    expected = [vdb_frame_path(tmp_path, f).name for f in FRAMES[:2]] if limit is None else []
    assert finished == expected, files
    for name in finished:
        assert files[name]["problem"] is None, (name, files[name])
        assert files[name]["grids"]["density"] > 0 and files[name]["grids"]["surface"] > 0
    # a whole frame's file is the one of an export that had room (same size: same content)
    assert [files[n]["size"] for n in finished] == sizes[:len(finished)]


def test_a_rerun_redoes_a_short_file_it_would_have_skipped(tmp_path):
    out = shot(tmp_path)
    export(out, usd=False, vdb=True)
    path = vdb_frame_path(out, 3)
    whole = path.read_bytes()
    path.write_bytes(whole[: len(whole) // 2])  # left by a foamfx that trusted pyopenvdb's write
    assert vdb_problem(path) is not None
    report = export(out, usd=False, vdb=True)
    assert report.count("vdb") == 1 and report.count("vdb", written=False) == len(FRAMES) - 1
    assert vdb_problem(path) is None
    assert path.read_bytes()[UUID_END:] == whole[UUID_END:]  # the same file but for its random UUID
    assert vdb.read(str(path), "density").activeVoxelCount() > 0


def test_validate_export_fails_on_frames_missing_against_the_cache(tmp_path):
    out = shot(tmp_path)
    export(out, usd=True, vdb=True)
    assert validate_export(out) == []
    vdb_frame_path(out, 4).unlink()  # an export that stopped after frame 3
    findings = validate_export(out)
    assert any(str(out / "vdb") in f and "not exported (4;" in f for f in findings), findings
    truncated = vdb_frame_path(out, 2)
    truncated.write_bytes(truncated.read_bytes()[:-100])
    findings = validate_export(out)
    assert any(str(truncated) in f and "truncated" in f for f in findings), findings


@pytest.mark.parametrize("cut", [0, 8, 100, 1000, -1])
def test_vdb_check_finds_every_truncation(tmp_path, cut):
    out = shot(tmp_path)
    export(out, usd=False, vdb=True, frames=(1, 1))
    data = vdb_frame_path(out, 1).read_bytes()
    short = tmp_path / "short.vdb"
    short.write_bytes(data[:cut] if cut >= 0 else data[:len(data) - 1])
    assert vdb_problem(short) is not None
    short.write_bytes(data)
    assert vdb_problem(short) is None
