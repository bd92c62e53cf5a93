"""The protocol's "IMO A.424(XI) conformity" section (issue 27): the readings, the limits at the
latitude used, the repeatability, the result in a sentence and the caveat on the reference's own
error. Every number is analysis.imo's, as the window and the JSON give it."""

from __future__ import annotations

from typing import Any

from ..analysis.imo import INTERVAL_S, MAX_LATITUDE, READINGS, ImoConformity, summary
from ..analysis.method import fmt

#: A reading taken further than this from its nominal instant is listed under the table.
OFF_NOMINAL_S = 1.0


def conformity_section(b: Any, c: ImoConformity) -> None:
    """Add the section to the protocol builder ``b`` (content.Builder) for the conformity ``c``."""
    from .content import esc, num

    q = b.q
    b.heading(3, "7.1&nbsp;&nbsp;IMO A.424(XI) conformity (gyrocompass, static conditions)")
    lat = f"{c.latitude_deg:g}°"
    b.para(
        "Resolution A.424(XI), 4.1.2–4.1.3, with the RS standing for the true heading: each run is one "
        f"run-up; its {READINGS} readings are the raw differences x = TS − RS (wrapped into [−180°, "
        "180°), neither centred nor with drift removed) at the samples nearest t<sub>0</sub> + k·"
        f"{INTERVAL_S / 60:.0f} min, k = 0…{READINGS - 1}, t<sub>0</sub> being the first sample kept "
        "after the stabilization trim (an instant in an excluded interval or a gap takes the nearest "
        "sample kept). The settle point error is the mean of the readings, the RMS the root mean square "
        "of their differences from that mean; the repeatability is the range (largest − smallest) of "
        "the settle point errors of the run-ups.",
        keep_with_next=True,
        space_after_mm=1.5,
    )
    if abs(c.latitude_deg) > MAX_LATITUDE:
        limits = f"none at φ = {lat}: 4.1.2 holds at latitudes up to {MAX_LATITUDE:g}°"
    else:
        limits = (
            f"|settle point error| ≤ 0.75°·sec φ = {q(c.limit_settle_point_error)}, RMS &lt; 0.25°·sec φ = "
            f"{q(c.limit_rms)}, repeatability ≤ 0.25°·sec φ = {q(c.limit_repeatability)}"
        )
    pairs = [
        ("Latitude φ used", f"{lat} (sec φ = {fmt(c.sec_latitude, 6)})"),
        ("Limits", limits),
    ]
    b.kv_table(pairs, columns=1, caption="IMO A.424(XI) limits", label_pct=24, min_rows=len(pairs))

    ok = c.applicable
    if ok:
        header = ["Run", "t<sub>0</sub> (s)", *(f"x<sub>{k + 1}</sub>" for k in range(READINGS))]
        rows = [
            [esc(r.name), num(round(r.reading_times_s[0], 3)), *(fmt(v, 4) for v in r.readings)] for r in ok
        ]
        b.grid_table(
            header,
            rows,
            caption=f"Readings x = TS − RS ({esc(b.u)}), 20 min apart from t<sub>0</sub>",
            align="l" + "r" * (READINGS + 1),
            min_rows=min(len(rows), 3),
            space_after_mm=1.0,
        )
        off = []
        for r in ok:
            t0 = r.reading_times_s[0]
            for k, t in enumerate(r.reading_times_s):
                nominal = t0 + k * INTERVAL_S
                if abs(t - nominal) > OFF_NOMINAL_S:
                    at = f"{num(round(t, 3))} s (not {num(nominal)} s)"
                    off.append(f"{esc(r.name)} x<sub>{k + 1}</sub> at {at}")
        note = (
            "Readings taken from the nearest sample kept (an excluded interval or a gap at the instant): "
            + "; ".join(off)
            + "."
            if off
            else "Every reading is within 1 s of its instant t<sub>0</sub> + k·20 min."
        )
        b.para(note, "small", space_after_mm=2.0)
    rows = []
    for r in c.runs:
        if not r.applicable:
            rows.append([esc(r.name), "—", "—", f"not applicable: {esc(r.reason)}"])
            continue
        mark = "pass" if r.passed else "<b>FAIL</b>"
        rows.append([esc(r.name), q(r.settle_point_error), q(r.rms), mark])
    b.grid_table(
        ["Run-up", "Settle point error", "RMS", "4.1.2"],
        rows,
        caption="Settle point error and RMS per run-up (4.1.2)",
        widths=[16, 20, 16, 48],
        align="lrrl",
        min_rows=min(len(rows), 3),
    )
    rep = c.repeatability
    if rep is None:
        rep_text = f"not assessed: it needs two applicable run-ups ({len(ok)} here)"
    else:
        rep_text = (
            f"range {q(rep.range)} over {len(rep.runs)} run-ups ({esc(', '.join(rep.runs))}), limit "
            f"{q(c.limit_repeatability)}: {'pass' if rep.passed else '<b>FAIL</b>'}"
        )
    sigma_ref = b.s.effective().sigma_ref
    b.kv_table(
        [
            ("Repeatability (4.1.3)", rep_text),
            ("Result", f"<b>{esc(summary(c))}</b>"),
            (
                "Note",
                "The readings are TS − RS and so include the reference sensor's own error (σ<sub>ref</sub> "
                f"= {q(sigma_ref)}): the RMS is conservative, it overstates the gyrocompass's own. The "
                "conformity is reported beside the verdicts and never changes them.",
            ),
        ],
        columns=1,
        label_pct=24,
        min_rows=3,
    )


__all__ = ["conformity_section"]
