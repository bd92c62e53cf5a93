"""The scripts of examples/ run from the checkout with no arguments, as a user would start them.

Each runs in a fresh interpreter with its temporary folder (TMPDIR) in the test's own, so what it
writes (the demo data, the table, the protocol) is found and checked here, and nothing is left in
the checkout.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pypdf
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
#: The demo's documented verdicts (heading_gui/io/demo.py, its README.txt).
DEMO_VERDICTS = {"run1": "good", "run2": "undecided", "run3": "bad", "run4": "good"}


def _checkout_files() -> list[str]:
    """The checkout's top level and examples/, without what tools running beside (pytest-xdist's
    other workers) may add: hidden folders (.hypothesis, .pytest_cache) and the bundle's build/, dist/."""
    names = [p.name for p in ROOT.iterdir()] + [f"examples/{p.name}" for p in EXAMPLES.iterdir()]
    others = ("build", "dist", "examples/__pycache__")
    return sorted(n for n in names if not n.startswith(".") and n not in others)


def run_example(name: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "TMPDIR": str(tmp_path), "TEMP": str(tmp_path), "TMP": str(tmp_path)}
    env["QT_QPA_PLATFORM"] = "offscreen"
    before = _checkout_files()
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        encoding="utf-8",
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert _checkout_files() == before  # nothing written into the checkout
    return proc


def test_there_are_the_three_examples() -> None:
    names = {p.name for p in EXAMPLES.glob("*.py")}
    assert {"batch_analyse.py", "plan_trial.py", "write_protocol.py"} <= names


def test_batch_analyse_writes_one_table_of_every_trial(tmp_path: Path) -> None:
    proc = run_example("batch_analyse.py", tmp_path)
    [out] = list(tmp_path.glob("heading-gui-batch-*/batch-results.xlsx"))
    assert f"wrote {out}" in proc.stdout
    folder = out.parent
    table = pd.read_excel(out, sheet_name="runs", engine="openpyxl")
    # Every included run of every project under the folder, as the projects list them.
    expected: list[tuple[str, str]] = []
    for path in sorted(folder.rglob("*.hgtrial")):
        d = json.loads(path.read_text(encoding="utf-8"))
        expected += [(path.name, r["name"]) for r in d["runs"] if r["include"]]
    runs = table[table["Run"] != "worst case"]
    assert sorted(zip(runs["Trial"], runs["Run"], strict=True)) == sorted(expected)
    # the demo's 4, 2 sensors × 2 runs of the three-sensor trial, the IMO A.424 trial's 3 run-ups
    assert len(expected) == 11
    # one worst-case row per sensor under test: 1 in the demo, 2 in the three-sensor trial, 1 IMO
    assert (table["Run"] == "worst case").sum() == 4
    demo = runs[runs["Trial"] == "demo.hgtrial"].set_index("Run")["Verdict"].to_dict()
    assert demo == DEMO_VERDICTS
    assert set(table[table["Trial"] == "demo.hgtrial"]["Trial verdict"]) == {"bad"}
    assert set(table["σ_max [°]"]) == {0.1, 0.15}  # the IMO trial's gyrocompass: 0.15°
    assert set(table[table["Trial"] == "imo_a424.hgtrial"]["σ_max [°]"]) == {0.15}
    assert set(table[table["Trial"] == "demo.hgtrial"]["σ_ref,max [°]"]) == {0.08}
    assert set(table[table["Trial"] == "three_sensors.hgtrial"]["σ_ref,max [°]"]) == {0.05}


def test_plan_trial_plans_for_a_chosen_and_a_measured_correlation(tmp_path: Path) -> None:
    proc = run_example("plan_trial.py", tmp_path)
    found = dict(re.findall(r"^(.+?): (practical|impractical|not reachable): ", proc.stdout, re.M))
    assert found == {
        "AR(1) errors, correlation time 1 s": "practical",
        "AR(1) errors, correlation time 60 s": "impractical",
        "errors as measured on the demo's run1": "practical",
        "errors as measured on the demo's run2": "practical",
        "errors as measured on the demo's run3": "practical",
        "errors as measured on the demo's run4": "impractical",  # τ = 900 s: the correlated run
    }
    hours = {k: float(h) for k, h in re.findall(r"^(.+?): \w+: ([\d.]+) h", proc.stdout, re.M)}
    # Longer correlation, longer run: the planned length grows with the correlation time.
    assert hours["AR(1) errors, correlation time 60 s"] > 24 > hours["AR(1) errors, correlation time 1 s"]
    assert hours["errors as measured on the demo's run4"] > 24
    assert not list(tmp_path.glob("heading-gui-plan-*"))  # its demo data were removed


def test_write_protocol_writes_the_demo_protocol_with_its_fields(qapp, tmp_path: Path) -> None:
    proc = run_example("write_protocol.py", tmp_path)
    [out] = list(tmp_path.glob("heading-gui-protocol-*/protocol HG-2024-017.pdf"))
    assert f"wrote {out} (overall verdict BAD, 4 runs)" in proc.stdout
    pages = pypdf.PdfReader(out).pages
    text = " ".join(re.sub(r"\s+", " ", p.extract_text()) for p in pages)
    assert "Test protocol No. HG-2024-017" in text
    for field in (
        "Test House Ltd",
        "B. Checker",
        "C. Approver",
        "Date of issue 2024-05-02",
        "Conditions sea state 3, 12 kn",
        "calibration certificate No. 17",
    ):
        assert field in text, field
    assert all(
        f"Page {i} of {len(pages)}" in re.sub(r"\s+", " ", p.extract_text()) for i, p in enumerate(pages, 1)
    )


@pytest.mark.parametrize("name", ["batch_analyse.py", "write_protocol.py"])
def test_examples_say_so_when_given_a_folder_without_trials(tmp_path: Path, name: str) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    arg = str(empty) if name == "batch_analyse.py" else str(empty / "missing.hgtrial")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), arg], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode != 0
    assert str(empty) in proc.stderr and "Traceback" not in proc.stderr
