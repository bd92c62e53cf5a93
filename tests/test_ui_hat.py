"""The hat in the window (issue 25, item 3): intervals and the known-σ_ref action withheld when
independence is rejected, sampling noise said as such, and what the hat cannot know in sight."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from heading_gui.analysis.hat import n_cornered_hat
from heading_gui.ui.sensors import SensorBar

OUTPUT = Path(__file__).parent / "output"
ROLES = {"ts": "TS", "rs": "RS", "aux": "AUX"}


def bar_with(qtbot, hat) -> SensorBar:
    verdict = SimpleNamespace(label="GOOD")
    analysis = SimpleNamespace(
        sensors=[SimpleNamespace(sensor=SimpleNamespace(name="ts"), result=SimpleNamespace(verdict=verdict))],
        verdict=verdict,
        hat=hat,
    )
    bar = SensorBar()
    qtbot.addWidget(bar)
    bar.resize(1100, 200)
    bar.set_analysis(analysis, ROLES)
    bar.show()
    bar.hat_button.setChecked(True)
    return bar


def simulate(sig, n, seed, common=None):
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((n, 3)) * np.array(sig)
    if common is not None:  # rs and aux share an error: rs = c + u, aux = 3c + u'
        c = rng.normal(0, common, n)
        e[:, 1] += c
        e[:, 2] += 3 * c
    return (50.0 + e) % 360.0


def test_rejected_independence_withholds_intervals_and_the_action(qtbot):
    hat = n_cornered_hat(["ts", "rs", "aux"], [simulate([0.1, 0.01, 0.03], 4000, 1, 0.03)], p=0.95)
    assert hat.sensor("rs").negative_significant
    bar = bar_with(qtbot, hat)
    emitted = []
    bar.use_sigma_ref.connect(lambda s, o: emitted.append(s))
    for i in range(3):
        assert bar.hat_table.item(i, 3).text() == "withheld (independence rejected)"
    assert "significantly negative" in bar.hat_table.item(1, 4).text()
    assert not bar.use_button.isEnabled() and "σ̂ of rs" not in bar.use_button.text()
    bar._on_use()  # even called directly, a biased σ̂ is never taken
    assert emitted == []
    assert bar.hat_limits.isVisible()
    assert "cannot be detected from the hat alone" in bar.hat_limits.text()
    assert "rejected" in bar.hat_limits.text()
    OUTPUT.mkdir(exist_ok=True)
    bar.grab().save(str(OUTPUT / "hat_rejected.png"))


def test_sampling_noise_is_said_and_a_zero_sigma_is_no_known_sigma_ref(qtbot):
    # 1:10:12: the RS's raw estimate is often negative by noise alone; find a replica where it is
    for seed in range(100):
        hat = n_cornered_hat(["ts", "rs", "aux"], [simulate([0.1, 0.01, 0.12], 5000, seed)], p=0.95)
        rs = hat.sensor("rs")
        if rs.negative and not rs.negative_significant:
            break
    else:
        raise AssertionError("no replica with a negative raw estimate")
    bar = bar_with(qtbot, hat)
    assert "consistent with zero (sampling noise)" in bar.hat_table.item(1, 4).text()
    assert "⚠" not in bar.hat_table.item(1, 4).text()
    assert bar.hat_table.item(1, 3).text().startswith("[0, ")
    assert not bar.use_button.isEnabled() and "zero" in bar.use_button.toolTip()
    assert bar.use_button.text() == "No known σ_ref from the hat: σ̂ of rs is 0"
    assert "rejected" not in bar.hat_limits.text() and "cannot be detected" in bar.hat_limits.text()
    OUTPUT.mkdir(exist_ok=True)
    bar.grab().save(str(OUTPUT / "hat_sampling_noise.png"))


def test_independent_errors_offer_the_rs_sigma(qtbot):
    hat = n_cornered_hat(["ts", "rs", "aux"], [simulate([0.1, 0.03, 0.05], 4000, 3)], p=0.95)
    bar = bar_with(qtbot, hat)
    emitted = []
    bar.use_sigma_ref.connect(lambda s, o: emitted.append(s))
    assert bar.use_button.isEnabled() and bar.use_button.text().startswith("Use σ̂ of rs")
    bar.use_button.click()
    assert emitted == [hat.sensor("rs").sigma]
    lo, hi = hat.sensor("rs").ci
    assert lo < 0.03 < hi
