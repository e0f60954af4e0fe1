"""benchmarks.bus takes its throughput cases in turns between one pair of processes, and
states each ratio as the median of ratios of windows measured next to each other."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys

import pytest

from benchmarks.bus import CASES, CYCLE, ratios
from tests.support import CHILD_ENV, EVENT_TIMEOUT_S, ROOT


def case(windows: list[float]) -> dict[str, object]:
    """A case's result as ``sub-all`` reports it (medians of its windows, and the windows)."""
    mbs = [w / 1000 for w in windows]
    return {"msgs": statistics.median(windows), "mb": statistics.median(mbs),
            "windows_msgs": windows, "windows_mb": mbs}


def test_a_ratio_is_the_median_of_cycle_by_cycle_ratios_not_of_the_cases_medians() -> None:
    # The machine halves its speed in the third cycle, between (a) and (r) and between (b)
    # and (c). Cycle by cycle, (c)/(b) is 0.9 but in that cycle; the cases' medians come from
    # different speeds and would give 45/100.
    a, r = [500.0, 500.0, 500.0, 250.0, 250.0], [200.0, 200.0, 100.0, 100.0, 100.0]
    b, c = [100.0, 100.0, 100.0, 50.0, 50.0], [90.0, 90.0, 45.0, 45.0, 45.0]
    got = ratios({name: case(w) for name, w in zip(CASES, (a, b, c, r), strict=True)}, {})
    assert got["(c)/(b) msgs/s"] == pytest.approx(0.9)
    assert got["(r)/(a) MB/s"] == pytest.approx(0.4)
    assert got["(b)/(a) msgs/s"] == pytest.approx(0.2)


def test_each_ratio_s_two_cases_sit_next_to_each_other_in_a_cycle() -> None:
    for pair in (("a", "r"), ("b", "c")):
        at = sorted(CYCLE.index(letter) for letter in pair)
        assert at[1] - at[0] == 1
    assert sorted(CYCLE) == sorted(CASES.values())


def test_every_case_is_measured_in_turns_over_a_real_router() -> None:
    # Windows long enough that a loaded machine still delivers something in each (a window
    # with no message is an error: the case's messages stopped).
    out = subprocess.run(
        [sys.executable, "-m", "benchmarks.bus", "--rounds", "1", "--only", "throughput",
         "--no-layouts", "--reps", "2", "--window", "0.4", "--warmup", "0.1", "--json"],
        capture_output=True, text=True, timeout=10 * EVENT_TIMEOUT_S, check=True,
        cwd=ROOT, env=CHILD_ENV)
    (round_,) = json.loads(out.stdout.strip().splitlines()[-1])["rounds"]
    assert set(round_) == set(CASES)
    for name in CASES:
        got = round_[name]
        assert len(got["windows_msgs"]) == len(got["windows_cpu_us"]) == 2, name
        assert got["msgs"] == statistics.median(got["windows_msgs"]), name
    got_ratios = ratios(round_, {})
    assert set(got_ratios) == {"(b)/(a) msgs/s", "(c)/(b) msgs/s", "(r)/(a) MB/s"}
