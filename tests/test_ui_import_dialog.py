"""The import dialog (issue 13, item 5): it guesses "All files make one run" when each file holds
one heading source, remembers the grouping chosen last, and says what is wrong in terms of its
own controls with the channel names the files hold (the loader's message keeps the CLI's flags)."""

from __future__ import annotations

import functools
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtWidgets import QDialog

from heading_gui.io.loader import RoleError
from heading_gui.io.pairing import load_run
from heading_gui.ui import dialogs

WAIT_MS = 30_000
T0 = datetime(2024, 5, 1, 12, 0, 0, tzinfo=UTC)
T_RS = np.round(np.arange(0, 300.0, 0.5), 3)
T_TS = np.round(np.arange(0, 300.0, 1.0) + 0.25, 3)


def nmea(talker: str, t: np.ndarray, seed: int) -> list[tuple[float, str]]:
    rng = np.random.default_rng(seed)
    h = np.mod(355.0 + 40.0 * np.sin(2 * np.pi * t / 90.0) + rng.normal(0, 0.03, t.size), 360.0)
    out = []
    for ti, hi in zip(t.tolist(), h.tolist(), strict=True):
        body = f"{talker},{hi:.2f},T"
        cs = functools.reduce(lambda a, c: a ^ ord(c), body, 0)
        d = T0 + timedelta(seconds=ti)
        out.append((ti, d.strftime("%Y-%m-%dT%H:%M:%S.") + f"{d.microsecond // 1000:03d}Z ${body}*{cs:02X}"))
    return out


def write(path: Path, rows: list[tuple[float, str]]) -> Path:
    path.write_text("".join(line + "\r\n" for _, line in sorted(rows)), encoding="ascii")
    return path


def csv(path: Path, n: int = 300) -> Path:
    t = np.arange(n) * 1.0
    rs = (350.0 + 0.05 * t) % 360.0
    ts = (rs + 0.2 + np.random.default_rng(1).normal(0, 0.05, n)) % 360.0
    path.write_text(
        "t,ts,rs\n" + "".join(f"{a:.1f},{b:.5f},{c:.5f}\n" for a, b, c in zip(t, ts, rs, strict=True)),
        encoding="utf-8",
    )
    return path


@pytest.fixture
def per_sensor(tmp_path) -> list[Path]:
    """One log per sensor: the gyro's HEHDT in one file, the GNSS compass's GPHDT in the other."""
    return [
        write(tmp_path / "gyro.log", nmea("HEHDT", T_TS, 1)),
        write(tmp_path / "gnss.log", nmea("GPHDT", T_RS, 2)),
    ]


def open_dialog(qtbot, paths: list[Path]) -> dialogs.ImportDialog:
    dlg = dialogs.ImportDialog(paths)
    qtbot.addWidget(dlg)
    qtbot.waitUntil(lambda: dlg.preview_ready and dlg._job is None, timeout=WAIT_MS)
    return dlg


def test_one_log_per_sensor_is_guessed_to_be_one_run(qtbot, per_sensor):
    dlg = open_dialog(qtbot, per_sensor)
    assert dlg.one_run.isChecked() and dlg.grouping_guessed
    assert dlg.preview_error is None and dlg.ok_button.isEnabled()
    (choice,) = dlg.choices()
    assert choice.files == per_sensor and choice.loaded is not None
    assert (
        choice.loaded.report["ts"]["channel"] == "HEHDT" and choice.loaded.report["rs"]["channel"] == "GPHDT"
    )
    # Independently: the same two files loaded as one run give the same pairs.
    direct = load_run(per_sensor)
    assert np.array_equal(choice.loaded.run.ts, direct.run.ts) and choice.loaded.run.n_raw == direct.run.n_raw
    assert "Each file holds one heading source" in dlg.status.text()


def test_per_file_chosen_by_the_user_is_explained_with_the_dialogs_controls(qtbot, per_sensor):
    dlg = open_dialog(qtbot, per_sensor)
    dlg.per_file.click()  # the user's own choice: kept, and the message says what to do instead
    qtbot.waitUntil(
        lambda: bool(dlg.preview_ready and dlg._job is None and dlg.preview_error), timeout=WAIT_MS
    )
    assert dlg.per_file.isChecked() and not dlg.grouping_guessed
    msg = dlg.preview_error
    assert "--ts" not in msg and "--rs" not in msg
    assert "HEHDT (300 sentences in gyro.log)" in msg
    assert f"choose “{dialogs.ONE_RUN_LABEL}”" in msg
    assert "Only one heading source: HEHDT" in dlg.report_view.toPlainText()
    assert dlg.ts_combo.itemText(0) == dialogs.AUTO  # no "(auto: HEHDT)" left from the one-run preview


def test_the_grouping_chosen_last_is_remembered(qtbot, tmp_path):
    a, b = csv(tmp_path / "a.csv"), csv(tmp_path / "b.csv")  # two sources each: no guess
    dlg = open_dialog(qtbot, [a, b])
    assert dlg.per_file.isChecked()  # the default
    dlg.one_run.click()
    dlg.done(QDialog.DialogCode.Accepted)
    again = open_dialog(qtbot, [a, b])
    assert again.one_run.isChecked() and not again.grouping_guessed
    again.per_file.click()
    again.done(QDialog.DialogCode.Accepted)
    assert open_dialog(qtbot, [a, b]).per_file.isChecked()
    # A cancelled dialog changes nothing.
    last = open_dialog(qtbot, [a, b])
    last.one_run.click()
    last.done(QDialog.DialogCode.Rejected)
    assert open_dialog(qtbot, [a, b]).per_file.isChecked()


def test_channels_that_cannot_be_told_apart(qtbot, tmp_path):
    rows = nmea("HEHDT", T_TS, 1) + nmea("GPHDT", T_RS, 2) + nmea("INHDT", T_RS + 0.1, 3)
    three = write(tmp_path / "three.log", rows)
    # The loader (and so the CLI) speaks of its flags, with channels these files hold.
    with pytest.raises(RoleError) as err:
        load_run([three])
    assert "choose them with --ts and --rs (e.g. --ts HEHDT --rs INHDT)" in str(err.value)
    assert err.value.kind == "cannot_tell"
    assert [c["name"] for c in err.value.channels] == ["INHDT", "GPHDT", "HEHDT"]  # likeliest RS first
    dlg = open_dialog(qtbot, [three])
    msg = dlg.preview_error
    assert "--ts" not in msg and "GPHDT" in msg and "INHDT" in msg and "HEHDT" in msg
    assert f"in “{dialogs.TS_LABEL}”" in msg and f"in “{dialogs.RS_LABEL}”" in msg
    # The channels offered are the files' own.
    offered = {dlg.ts_combo.itemText(i) for i in range(1, dlg.ts_combo.count())}
    assert offered == {"HEHDT", "GPHDT", "INHDT"}
    dlg.ts_combo.setCurrentText("XXHDT")
    dlg.rs_combo.setCurrentText("GPHDT")
    qtbot.waitUntil(lambda: dlg._job is None and "XXHDT" in (dlg.preview_error or ""), timeout=WAIT_MS)
    assert f"(chosen in “{dialogs.TS_LABEL}”)" in dlg.preview_error and "--ts" not in dlg.preview_error
    dlg.ts_combo.setCurrentText("HEHDT")
    qtbot.waitUntil(lambda: dlg._job is None and dlg.preview_error is None, timeout=WAIT_MS)
    assert dlg.ok_button.isEnabled()
