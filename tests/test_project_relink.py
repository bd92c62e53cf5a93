"""Finding a trial's moved input files (Qt-free): by name and SHA-256, beside the project and beside
the other inputs; "Locate all in folder" tells same, different and missing files apart."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest

from heading_gui.io.project import file_name, find_moved_file, load_project
from heading_gui.resources import demo_dir


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def demo_copy(folder: Path) -> Path:
    shutil.copytree(demo_dir(), folder)
    return folder / "demo.hgtrial"


def set_files(project: Path, files: dict[str, str]) -> None:
    d = json.loads(project.read_text(encoding="utf-8"))
    for r in d["runs"]:
        if r["name"] in files:
            r["files"] = [files[r["name"]]]
    project.write_text(json.dumps(d), encoding="utf-8")


def test_file_name_of_paths_written_on_any_system():
    assert file_name("data/run2.csv") == "run2.csv"
    assert file_name("..\\data\\run2.csv") == "run2.csv"
    assert file_name("C:\\trials\\x\\run2.csv") == "run2.csv"
    assert file_name("run2.csv") == "run2.csv"


def test_find_moved_file_wants_the_same_name_and_the_same_bytes(tmp_path):
    a, b, c = (tmp_path / n for n in "abc")
    for f in (a, b, c):
        f.mkdir()
    (a / "run.csv").write_bytes(b"t,ts,rs\n0,1,1\n")  # same name, other contents
    (b / "other.csv").write_bytes(b"t,ts,rs\n0,1,2\n")  # the contents under another name
    (c / "run.csv").write_bytes(b"t,ts,rs\n0,1,2\n")
    want = hashlib.sha256(b"t,ts,rs\n0,1,2\n").hexdigest()
    assert find_moved_file("run.csv", want, [a, b, c]) == c / "run.csv"
    assert find_moved_file("run.csv", want, [a, b]) is None
    assert find_moved_file("run.csv", want, []) is None


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="FIFOs are POSIX")
def test_a_fifo_of_that_name_is_no_candidate_and_is_never_waited_on(tmp_path):
    os.mkfifo(tmp_path / "run.csv")
    assert find_moved_file("run.csv", "0" * 64, [tmp_path]) is None


def test_relink_candidates_look_beside_the_project_and_beside_the_found_inputs(tmp_path):
    project = demo_copy(tmp_path / "trial")
    folder = project.parent
    (folder / "data").mkdir()
    os.replace(folder / "run1.csv", folder / "data" / "run1.csv")
    os.replace(folder / "run2.csv", folder / "data" / "run2.csv")
    # run1 is found where the project says; run2's stored folder is gone (it sits beside run1);
    # run3's stored folder is gone (it sits beside the project); run4's file is a changed copy.
    set_files(project, {"run1": "data/run1.csv", "run2": "old/run2.csv", "run3": "gone/run3.csv"})
    expected4 = sha(folder / "run4.csv")
    (folder / "run4.csv").unlink()
    (folder / "data" / "run4.csv").write_text("t,ts,rs\n0,1,1\n1,2,2\n2,3,3\n", encoding="utf-8")
    p = load_project(project)
    e1, e2, e3, e4 = p.runs
    assert p.search_folders() == [folder, folder / "data"]
    assert p.relink_candidates(e1) == {}  # present: not looked for
    assert p.relink_candidates(e2) == {0: folder / "data" / "run2.csv"}
    assert p.relink_candidates(e3) == {0: folder / "run3.csv"}
    assert sha(folder / "data" / "run4.csv") != expected4
    assert p.relink_candidates(e4) == {}  # the same name with other contents is never taken
    # The candidate is the recorded file: the import checks the bytes it parses against the hash.
    e2.files = [str(folder / "data" / "run2.csv")]
    assert p.load_run(e2).run.source["files"][0]["sha256"] == e2.sha256[0]


def test_locate_in_folder_says_which_files_are_the_same_which_differ_and_which_are_missing(tmp_path):
    project = demo_copy(tmp_path / "trial")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    moved = tmp_path / "moved"
    moved.mkdir()
    for n in (1, 2, 3):
        os.replace(project.parent / f"run{n}.csv", moved / f"run{n}.csv")
    with open(moved / "run2.csv", "a", encoding="utf-8") as fh:
        fh.write("3600.00,10.00000,10.00000\n")
    os.replace(moved / "run3.csv", elsewhere / "run3.csv")
    p = load_project(project)
    got = {m.run: m for m in p.locate_in_folder(moved, p.runs)}
    assert got["run1"].status == "same" and got["run1"].candidate == moved / "run1.csv"
    assert got["run2"].status == "differs" and got["run2"].sha256 == sha(moved / "run2.csv")
    assert got["run3"].status == "absent"
    assert got["run4"].status == "present"  # still beside the project
    assert "re-linked" in got["run1"].describe()
    text = got["run2"].describe()
    assert "NOT the file added" in text and "contents differ" in text and "not re-linked" in text
    assert sha(moved / "run2.csv")[:16] in text and p.runs[1].sha256[0][:16] in text
    assert got["run3"].describe() == f"run3: no file named run3.csv in {moved}"
