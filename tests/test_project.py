"""The trial project file: round trip, validation, hash checks, atomic writes."""

import json
import os

import pytest

from heading_gui.analysis import Norms, Settings
from heading_gui.io.demo import write_demo_trial
from heading_gui.io.project import FORMAT_VERSION, Project, ProjectError, TrialMeta, load_project


@pytest.fixture
def demo(tmp_path):
    write_demo_trial(tmp_path / "demo")
    return tmp_path / "demo"


def test_demo_project_round_trip(demo, tmp_path):
    p = load_project(demo / "demo.hgtrial")
    assert [r.name for r in p.runs] == ["run1", "run2", "run3", "run4"]
    assert p.runs[0].files == ["run1.csv"]
    assert p.settings.m == 0.7 and p.settings.trim_start == 900.0
    assert p.meta.latitude == 59.9
    # Saving elsewhere rewrites the relative paths so the runs are still found.
    p.runs[1].excluded = [(1000.0, 1200.0)]
    target = tmp_path / "elsewhere" / "copy.hgtrial"
    target.parent.mkdir()
    p.save(target)
    q = load_project(target)
    assert q.runs[0].files == ["../demo/run1.csv"]
    assert q.runs[1].excluded == [(1000.0, 1200.0)]
    assert q.settings == p.settings and q.meta == p.meta
    assert q.resolve(q.runs[0].files[0]).resolve() == (demo / "run1.csv").resolve()
    loaded = q.load_run(q.runs[1])
    assert loaded.run.excluded == ((1000.0, 1200.0),)
    assert json.loads(target.read_text())["format_version"] == FORMAT_VERSION


def test_changed_input_is_reported_never_used(demo):
    p = load_project(demo / "demo.hgtrial")
    with open(demo / "run2.csv", "a") as fh:
        fh.write("99999.00,1.0,1.0\n")
    with pytest.raises(ProjectError, match=r"run 'run2'.*run2.csv has changed"):
        p.load_runs()
    os.remove(demo / "run3.csv")
    with pytest.raises(ProjectError, match=r"run3\.csv not found"):
        p.load_run(p.runs[2])


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("format_version"), "format_version"),
        (lambda d: d.update(format_version=99), "newer"),
        (lambda d: d.update(format_version="1"), "format_version must be"),
        (lambda d: d["settings"].update(m=2.0), "settings.m"),
        (lambda d: d["settings"]["norms"].update(sigma_max=-1), "sigma_max"),
        (lambda d: d["sources"][0].update(sha256=["xyz"]), "not a SHA-256"),
        (lambda d: d["sources"][0].update(files=[]), "no input files"),
        (lambda d: d["runs"][1].update(name="run1"), "two runs are named"),
        (lambda d: d["runs"][0].update(excluded=[[5, 1]]), "start < end"),
        (lambda d: d["meta"].update(latitude=123), "latitude"),
        (lambda d: d["meta"].update(shipp="x"), "unknown keys: shipp"),
        (lambda d: d["sources"][0]["options"].update(bogus=1), "options: unknown keys"),
        (lambda d: d["runs"][0].update(source="nowhere"), "runs[1].source: no source named"),
        (lambda d: d["runs"][0].update(window=[5, 1]), "runs[1].window: [5, 1]"),
        (lambda d: d["runs"][0].update(sensor="GX"), "runs[1].sensor: no sensor under test"),
        (lambda d: d["runs"][0].update(files=["run1.csv"]), "runs[1]: unknown keys: files"),
        (lambda d: d["sensors"].append({"name": "X", "role": "ref"}), "sensors[3].role"),
        (lambda d: d["sensors"].append({"name": "X", "role": "RS"}), "more than one sensor has the role RS"),
        (lambda d: d["sensors"].append({"name": "ts"}), "two sensors are named"),
        (lambda d: d["sensors"][0].update(norm=True), "sensors[1].norm"),
        (lambda d: d["sensors"][0].update(norm=-0.1), "sensors[1].norm must be a number > 0"),
        (lambda d: d["sources"][0].update(channels=[1]), "sources[1].channels[1]"),
        (lambda d: d["sources"][1].update(name="run1"), "two sources are named"),
        (lambda d: d.update(runs={}), "runs must be a list"),
    ],
)
def test_invalid_projects_say_what_is_wrong(demo, mutate, message):
    d = json.loads((demo / "demo.hgtrial").read_text())
    mutate(d)
    bad = demo / "bad.hgtrial"
    bad.write_text(json.dumps(d))
    with pytest.raises(ProjectError) as e:
        load_project(bad)
    assert message in str(e.value) and "bad.hgtrial" in str(e.value)


@pytest.mark.parametrize("content", [b"", b"{", b"\xff\xfe garbage", b"[1, 2]", b"null", b"[" * 100_000])
def test_garbage_project_files(tmp_path, content):
    f = tmp_path / "g.hgtrial"
    f.write_bytes(content)
    with pytest.raises(ProjectError, match=r"g\.hgtrial"):
        load_project(f)


def test_save_is_atomic_and_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    p = Project(meta=TrialMeta(title="T"), settings=Settings(Norms(0.1, 0.1)))
    target = tmp_path / "t.hgtrial"
    p.save(target)
    before = target.read_bytes()
    p.meta.title = "changed"

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        p.save(target)
    assert target.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["t.hgtrial"]  # no temp file left behind
