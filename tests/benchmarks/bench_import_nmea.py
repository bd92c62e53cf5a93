"""Benchmark: import of a 12-hour NMEA log, against a per-line pynmea2 baseline.

Run with ``uv run python tests/benchmarks/bench_import_nmea.py``. Not collected by pytest.

The log has two interleaved 10 Hz heading channels (HEHDT from the gyro under test, GPHDT from a
GNSS compass), an ISO 8601 logger timestamp on every line and a turning heading that wraps through
0°/360°: 864 000 sentences, about 38 MB. Reading, parsing with checksums and aligning (the
target's scope) must be at least 20x faster than a per-line loop of ``datetime.fromisoformat`` +
``pynmea2.parse(check=True)`` (timed on a 50 000-line slice and scaled), and the peak traced memory
of the whole ``load_run`` below 3x the file size. The whole ``load_run``, which also hashes the
file and estimates the lag, is timed beside it and its ratio printed for information.

pynmea2 is not a project dependency; install it by hand (``uv pip install pynmea2``) for the
baseline. Without it the baseline is skipped and only the figures of the loader are printed.
"""

from __future__ import annotations

import sys
import tempfile
import time
import tracemalloc
from datetime import datetime
from pathlib import Path

import numpy as np

HOURS = 12.0
RATE_HZ = 10.0
BASELINE_LINES = 50_000
ROUNDS = 7  # best of 7 on each side: the shared machine's speed drifts by +-30 % within seconds
TARGET_SPEEDUP = 20.0
TARGET_MEMORY = 3.0


def _true_heading(t: np.ndarray) -> np.ndarray:
    """Legs and turns with yaw oscillation, starting near north so it wraps through 0/360."""
    turns = 40.0 * np.sin(2 * np.pi * t / 1800.0) + 25.0 * np.sin(2 * np.pi * t / 420.0 + 1.0)
    yaw = 1.2 * np.sin(2 * np.pi * t / 9.0) + 0.8 * np.sin(2 * np.pi * t / 13.7 + 0.4)
    return np.mod(355.0 + turns + yaw + 0.004 * t, 360.0)


def _checksums(bodies: np.ndarray) -> np.ndarray:
    """XOR checksum of each body (fixed-width byte strings padded with NULs, which XOR as 0)."""
    arr = bodies.view(np.uint8).reshape(bodies.size, -1)
    return np.bitwise_xor.reduce(arr, axis=1)


def write_log(path: Path, hours: float = HOURS, rate_hz: float = RATE_HZ, seed: int = 1) -> int:
    """Write the benchmark log; returns the number of sentences."""
    rng = np.random.default_rng(seed)
    n = round(hours * 3600 * rate_hz)
    t_rs = np.arange(n) / rate_hz
    t_ts = t_rs + 0.05  # interleaved: the gyro half a period after the GNSS compass
    h_ts = np.mod(_true_heading(t_ts - 0.2) + 0.3 + rng.normal(0, 0.05, n), 360.0)
    h_rs = np.mod(_true_heading(t_rs) + rng.normal(0, 0.03, n), 360.0)
    t0 = np.datetime64("2024-05-01T00:00:00", "ms")
    with open(path, "wb") as fh:
        step = 200_000
        for i in range(0, n, step):
            sl = slice(i, min(i + step, n))
            m = sl.stop - sl.start
            both_t = np.empty(2 * m, dtype="datetime64[ms]")
            both_t[0::2] = t0 + (t_rs[sl] * 1000).round().astype("timedelta64[ms]")
            both_t[1::2] = t0 + (t_ts[sl] * 1000).round().astype("timedelta64[ms]")
            stamps = np.datetime_as_string(both_t, unit="ms")
            heads = np.empty(2 * m, dtype=np.float64)
            heads[0::2] = h_rs[sl]
            heads[1::2] = h_ts[sl]
            heads = np.round(heads, 2) % 360.0
            talkers = np.tile(np.array(["GPHDT", "HEHDT"]), m)
            bodies = np.char.add(np.char.add(talkers, ","), np.char.mod("%.2f", heads))
            bodies = np.char.add(bodies, ",T")
            cs = _checksums(bodies.astype("S"))
            lines = [
                f"{s}Z ${b}*{c:02X}\r\n"
                for s, b, c in zip(stamps.tolist(), bodies.tolist(), cs.tolist(), strict=True)
            ]
            fh.write("".join(lines).encode("ascii"))
    return 2 * n


def baseline_per_line(path: Path, n_lines: int = BASELINE_LINES) -> float | None:
    """Seconds per line of a per-line loop over the file: datetime.fromisoformat + pynmea2.parse(check=True).

    None without pynmea2.
    """
    try:
        import pynmea2  # type: ignore[import-not-found]
    except ImportError:
        return None
    t0 = time.perf_counter()
    out_t, out_h = [], []
    with open(path, encoding="ascii", errors="replace") as fh:
        for _, text in zip(range(n_lines), fh, strict=False):
            stamp, sentence = text.strip().split(" ", 1)
            out_t.append(datetime.fromisoformat(stamp).timestamp())
            msg = pynmea2.parse(sentence, check=True)
            out_h.append(float(msg.heading))
    return (time.perf_counter() - t0) / n_lines


def bench_nmea(hours: float = HOURS) -> dict[str, float | bool | None]:
    """Generate the log, time load_run against the baseline and measure peak memory."""
    from heading_gui.io.align import align
    from heading_gui.io.nmea import parse_nmea_bytes
    from heading_gui.io.pairing import load_run

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "trial.log"
        t0 = time.perf_counter()
        n = write_log(path, hours=hours)
        size = path.stat().st_size
        print(f"generated {n} sentences, {size / 1e6:.1f} MB in {time.perf_counter() - t0:.1f} s")

        load_run([path])  # warm-up: imports, page cache
        # The machine may be shared: interleave the measurements and keep the best of each, so
        # that a busy moment does not favour either side. The target's scope is "parsed,
        # checksum-checked and aligned": read + parse (with checksums) + align. The whole
        # load_run adds the SHA-256 of the file (on the second core) and the lag estimate; it is
        # timed too and printed for information.
        times, full_times, base_times = [], [], []
        for _ in range(ROUNDS):
            t0 = time.perf_counter()
            with open(path, "rb") as fh:
                data = fh.read()
            imp = parse_nmea_bytes(data, path.name)
            del data
            by_name = {c.name: c for c in imp.channels}
            aligned = align(by_name["HEHDT"], by_name["GPHDT"])
            times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            loaded = load_run([path])
            full_times.append(time.perf_counter() - t0)
            per = baseline_per_line(path)
            if per is not None:
                base_times.append(per)
        best = min(times)
        run = loaded.run
        assert aligned.t.size == run.t.size  # the same epochs as the full loader
        print(
            f"parse + checksums + align: best {best:.3f} s of {', '.join(f'{x:.3f}' for x in times)}; "
            f"{aligned.t.size} aligned samples"
        )
        print(
            f"whole load_run (also SHA-256 and lag estimate): best {min(full_times):.3f} s of "
            f"{', '.join(f'{x:.3f}' for x in full_times)}; TS={loaded.report['ts']['channel']}, "
            f"RS={loaded.report['rs']['channel']}, lag {loaded.alignment['lag_s']}"
        )

        tracemalloc.start()
        load_run([path])
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        mem_ratio = peak / size
        print(f"peak traced memory {peak / 1e6:.1f} MB = {mem_ratio:.2f}x the file size")

        per_line = min(base_times) if base_times else None
        if per_line is None:
            print("baseline SKIPPED: pynmea2 is not installed (uv pip install pynmea2)")
            speedup = None
        else:
            base_total = per_line * n
            speedup = base_total / best
            print(
                f"baseline (fromisoformat + pynmea2.parse(check=True)): {per_line * 1e6:.2f} us/line "
                f"-> {base_total:.2f} s for {n} lines (scaled from {BASELINE_LINES})"
            )
            print(f"speed-up {speedup:.1f}x (target >= {TARGET_SPEEDUP:.0f}x)")
            print(f"speed-up of the whole load_run: {base_total / min(full_times):.1f}x (information)")
    ok_speed = speedup is None or speedup >= TARGET_SPEEDUP
    ok_mem = mem_ratio < TARGET_MEMORY
    print(f"speed: {'PASS' if ok_speed else 'FAIL'}{' (baseline skipped)' if speedup is None else ''}")
    print(f"memory: {'PASS' if ok_mem else 'FAIL'} ({mem_ratio:.2f}x, target < {TARGET_MEMORY:.0f}x)")
    return {
        "seconds": best,
        "speedup": speedup,
        "memory_ratio": mem_ratio,
        "passed": bool(ok_speed and ok_mem),
    }


def main() -> int:
    hours = float(sys.argv[1]) if len(sys.argv) > 1 else HOURS
    result = bench_nmea(hours)
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
