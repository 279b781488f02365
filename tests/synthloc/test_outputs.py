"""synthloc.outputs: the folder lock (two processes), the record, the one output-folder rule."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from synthloc import fileio, outputs
from synthloc.errors import DiskFullError, FolderInUseError

ROOT = Path(__file__).resolve().parents[2]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_second_writer_is_refused_at_once_naming_the_folder_and_the_holder(tmp_path):
    with outputs.folder_lock(tmp_path, "synthgen generate"):
        holder = json.loads((tmp_path / outputs.HOLDER).read_text())
        assert holder["pid"] == os.getpid() and holder["command"] == "synthgen generate"
        with pytest.raises(FolderInUseError, match=rf"--out {tmp_path} is being written by another run "
                                                   rf"\(synthgen generate, pid {os.getpid()}, started "):
            with outputs.output_folder(tmp_path, "synthgen generate"):
                pass
    # Released: neither the lock nor the holder stays behind, and the folder is free again.
    assert list(tmp_path.iterdir()) == []
    with outputs.output_folder(tmp_path, "synthgen generate"):
        pass


def test_a_lock_held_by_another_process(tmp_path):
    """Two real processes: one holds the folder (until told to stop), the other is refused."""
    folder = tmp_path / "out"
    folder.mkdir()
    stop = tmp_path / "stop"
    code = ("import sys, time, pathlib; from synthloc import outputs\n"
            "with outputs.folder_lock(sys.argv[1], 'detect train'):\n"
            "    print('locked', flush=True)\n"
            "    while not pathlib.Path(sys.argv[2]).exists(): time.sleep(0.02)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(folder), str(stop)], stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(FolderInUseError, match=rf"is being written by another run \(detect train, pid {holder.pid}"):
            with outputs.output_folder(folder, "detect train", require_empty=False):
                pass
    finally:
        stop.touch()
        assert holder.wait(timeout=30) == 0
    with outputs.output_folder(folder, "detect train", require_empty=False):  # free once it has ended
        pass


def test_a_killed_holder_leaves_a_free_folder(tmp_path):
    code = ("import os, sys; from synthloc import outputs\n"
            "with outputs.folder_lock(sys.argv[1], 'synthgen assets'):\n"
            "    os._exit(9)\n")  # no clean-up: as kill -9 leaves it
    assert subprocess.run([sys.executable, "-c", code, str(tmp_path)], env={**os.environ, "PYTHONPATH": str(ROOT)}
                          ).returncode == 9
    assert (tmp_path / outputs.LOCK).exists()  # the stale lock and holder files...
    with outputs.output_folder(tmp_path, "synthgen assets"):  # ...neither block nor count as files
        pass
    assert list(tmp_path.iterdir()) == []


def test_record_is_the_basis_of_overwrite(tmp_path):
    folder = tmp_path / "maps"
    with outputs.files_into("stereo disparity", [("--out", folder, ["a.pfm", "b.pfm"])]):
        for name in ("a.pfm", "b.pfm"):
            (folder / name).write_bytes(b"map")
    (folder / "notes.txt").write_bytes(b"mine")
    record = json.loads((folder / outputs.RECORD).read_text())
    assert record == {"format": 1, "command": "stereo disparity", "files": ["a.pfm", "b.pfm"]}
    # Without --overwrite a folder that holds files is refused.
    with pytest.raises(FileExistsError, match=rf"--out {folder} already holds files: pass --overwrite"):
        with outputs.files_into("stereo disparity", [("--out", folder, ["a.pfm"])]):
            pass
    # Another command's outputs are foreign: refused, never removed.
    with pytest.raises(FileExistsError, match=r"holds a.pfm, b.pfm, notes.txt but is no stereo depth-labels output"):
        with outputs.files_into("stereo depth-labels", [("--out", folder, ["a.pfm"])], overwrite=True):
            pass
    assert sorted(_files(folder)) == [outputs.RECORD, "a.pfm", "b.pfm", "notes.txt"]
    # notes.txt is not among the earlier run's files: refused too (it would sit among the maps).
    with pytest.raises(FileExistsError, match=r"holds notes.txt, which no earlier stereo disparity run wrote there"):
        with outputs.files_into("stereo disparity", [("--out", folder, ["a.pfm"])], overwrite=True):
            pass
    (folder / "notes.txt").unlink()
    with outputs.files_into("stereo disparity", [("--out", folder, ["a.pfm"])], overwrite=True):
        assert outputs.visible_entries(folder) == []  # a.pfm and b.pfm, of the earlier run, removed
        (folder / "a.pfm").write_bytes(b"new")
    assert json.loads((folder / outputs.RECORD).read_text())["files"] == ["a.pfm"]


def test_a_record_never_removes_anything_outside_its_folder(tmp_path):
    folder, outside = tmp_path / "out", tmp_path / "precious.txt"
    folder.mkdir()
    outside.write_text("keep")
    (folder / outputs.RECORD).write_text(json.dumps({"format": 1, "command": "x", "files": ["../precious.txt",
                                                                                           str(outside)]}))
    with outputs.output_folder(folder, "x", overwrite=True) as opened:
        assert opened.recorded and opened.earlier == []
        opened.remove_earlier()
    assert outside.read_text() == "keep"


def test_stale_staging_is_removed_and_a_new_folder_left_unused_goes(tmp_path):
    folder = tmp_path / "assets" / "backgrounds"
    folder.mkdir(parents=True)
    (folder / ".staging.k3j9x0_q.tmp").mkdir()  # what a kill -9 of an assets run leaves
    (folder / ".staging.k3j9x0_q.tmp" / "forest_000.jpg").write_bytes(b"half")
    (folder / ".forest_001.jpg.ab12cd34.tmp.jpg").write_bytes(b"half")
    with outputs.output_folder(folder, "synthgen assets"):
        pass
    assert list(folder.iterdir()) == []
    fresh = tmp_path / "new" / "deeper"
    with pytest.raises(ValueError, match="bad input"):
        with outputs.output_folder(fresh, "synthgen generate"):
            raise ValueError("bad input")
    assert not (tmp_path / "new").exists()  # the folders it made for the lock are gone again


def test_staged_files_are_all_or_nothing(tmp_path):
    with outputs.output_folder(tmp_path / "cut", "synthgen cutouts") as folder:
        with pytest.raises(RuntimeError):
            with outputs.staged_files(folder.path) as staged:
                (staged / "a.png").write_bytes(b"a")
                raise RuntimeError("killed half way")
        assert outputs.visible_entries(folder.path) == []
        with outputs.staged_files(folder.path) as staged:
            (staged / "a.png").write_bytes(b"a")
        folder.record(["a.png"])
    assert sorted(_files(tmp_path / "cut")) == [outputs.RECORD, "a.png"]


def test_names_derived_from_inputs_must_differ(tmp_path):
    outputs.check_unique_names([(Path("x/a.png"), "a.png"), (Path("x/a.jpg"), "a.jpg")], "--overlays")
    with pytest.raises(ValueError, match=r"--depth-maps: x/a.png and x/a.jpg would both be written as a.pfm"):
        outputs.check_unique_names([(Path("x/a.png"), "a.pfm"), (Path("x/a.jpg"), "a.pfm")], "--depth-maps")


def test_a_full_disk_names_the_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    target = tmp_path / "annotations.json"
    target.write_text("old")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(fileio.os, "fsync", full)
    with pytest.raises(DiskFullError, match=rf"cannot write {target}: the disk is full \(No space left on device\)"):
        fileio.write_json_atomic(target, {"images": []})
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["annotations.json"]


def test_the_cli_reports_a_full_disk_and_a_busy_folder_in_one_line(tmp_path, capsys, monkeypatch):
    from synthgen.cli import main

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(fileio.os, "fsync", full)
    assert main(["assets", "--out", str(tmp_path / "a"), "--num-trunks", "1", "--num-backgrounds", "0",
                 "--num-distractors", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "the disk is full" in err and "internal error" not in err
    assert f"cannot write {tmp_path / 'a' / 'foregrounds' / 'trunk'}/trunk_000.png" in err  # not the staging copy
    assert not (tmp_path / "a").exists()
    monkeypatch.undo()
    busy = tmp_path / "busy"
    (busy / "backgrounds").mkdir(parents=True)
    with outputs.folder_lock(busy / "backgrounds", "synthgen assets"):
        assert main(["assets", "--out", str(busy), "--num-trunks", "0", "--num-distractors", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"--out {busy / 'backgrounds'} is being written by another run" in err


def test_a_record_never_reaches_through_a_symlinked_folder(tmp_path):
    folder, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    folder.mkdir()
    elsewhere.mkdir()
    (elsewhere / "precious.png").write_bytes(b"keep")
    (folder / "link").symlink_to(elsewhere, target_is_directory=True)
    (folder / outputs.RECORD).write_text(json.dumps({"format": 1, "command": "x", "files": ["link/precious.png",
                                                                                           "link"]}))
    with outputs.output_folder(folder, "x", overwrite=True) as opened:
        assert opened.earlier == ["link"]  # the link itself may go, never what it points to
        opened.remove_earlier()
    assert (elsewhere / "precious.png").read_bytes() == b"keep" and not (folder / "link").exists()


def test_a_run_that_fails_before_writing_leaves_nothing(tmp_path):
    folder = tmp_path / "labels"
    with pytest.raises(ValueError):
        with outputs.files_into("stereo depth-labels", [("--out", folder, ["a.pfm"])]):
            raise ValueError("the first input is unreadable")
    assert not folder.exists()
