"""run_all's reading of benchmarks.bus: issue #12's layout figures, per round, judged."""

from __future__ import annotations

from typing import Any

import pytest

from benchmarks.figures import Figure, layout_figures, read_recorder


def layout_round(peer: float, routed: float, two: float, rtt: tuple[float, float, float]
                 ) -> dict[str, Any]:
    return {name: {"msgs": msgs, "mb": 1.0, "rtt_us": us, "bus_rtt_us": us}
            for name, msgs, us in zip(("peer", "routed", "two-router"), (peer, routed, two),
                                      rtt, strict=True)}


def test_layout_ratios_are_medians_of_rounds_with_their_targets() -> None:
    rounds = [layout_round(100.0, 90.0, 50.0, (10.0, 15.0, 30.0)),
              layout_round(100.0, 70.0, 60.0, (10.0, 25.0, 40.0)),
              layout_round(100.0, 85.0, 55.0, (10.0, 18.0, 35.0))]
    figs = {f.name: f for f in layout_figures(rounds, [1.0, 2.0])}
    msgs = figs["layout routed/peer msgs/s"]
    assert msgs.values == [0.9, 0.7, 0.85] and msgs.value == 0.85 and msgs.met is True
    rtt = figs["layout routed/peer round trip"]
    assert rtt.value == 1.8 and rtt.met is True and rtt.target == "≤ 2"
    assert figs["layout two-router/peer msgs/s"].value == 0.55
    assert figs["layout two-router/peer round trip"].met is None  # reported, no target
    assert msgs.loads == [1.0, 2.0]


def test_a_routed_layout_slower_than_its_target_is_not_met() -> None:
    figs = {f.name: f for f in layout_figures([layout_round(100.0, 50.0, 40.0,
                                                            (10.0, 30.0, 40.0))], [])}
    assert figs["layout routed/peer msgs/s"].met is False
    assert figs["layout routed/peer round trip"].met is False


def test_a_run_without_layouts_says_so() -> None:
    (fig,) = layout_figures([], [])
    assert fig.value is None and "without layouts" in fig.note


def test_a_benchmark_measured_again_replaces_its_earlier_figures() -> None:
    from benchmarks.run_all import merged

    def part(date: str, load: float, *figures: tuple[str, str, float]) -> dict[str, Any]:
        return {"meta": {"date": date, "load_min": load, "load_max": load, "cpus": 2},
                "extras": {},
                "figures": [Figure(b, n, [v], "x").to_dict() for b, n, v in figures]}

    figures, _, meta = merged([
        part("2026-12-17 23:19 UTC to 2026-12-17 23:44 UTC", 6.0,
             ("world", "fast", 1.0), ("bus", "ratio", 0.5)),
        part("2026-12-21 19:07 UTC", 12.0, ("world", "fast", 2.0), ("world", "new", 3.0)),
    ])
    assert [(f.benchmark, f.name, f.values) for f in figures] == [
        ("world", "fast", [2.0]), ("world", "new", [3.0]), ("bus", "ratio", [0.5])]
    assert meta["date"] == "2026-12-17 23:19 UTC to 2026-12-21 19:07 UTC"
    assert (meta["load_min"], meta["load_max"]) == (6.0, 12.0)


def merge_part(date: str, rounds: int, seeds: int, load: float, *benchmarks: str
               ) -> dict[str, Any]:
    """A results.json of one run of ``benchmarks``."""
    return {"meta": {"date": date, "load_min": load, "load_max": load + 1.0, "cpus": 2,
                     "mode": "full", "rounds": rounds, "scale_seeds": seeds},
            "extras": {}, "figures": [Figure(b, "f", [1.0]).to_dict() for b in benchmarks]}


def test_a_record_merged_from_runs_of_different_rounds_names_each_run() -> None:
    from benchmarks.run_all import markdown, merged

    figures, _, meta = merged([merge_part("13:06 to 13:37", 3, 9, 1.0, "bus", "world", "scale"),
                               merge_part("14:00", 2, 2, 30.0, "learner"),  # replaced below
                               merge_part("15:20 to 15:26", 5, 5, 2.0, "bus", "learner")])
    head = markdown(figures, meta).splitlines()[0]
    # The replaced run is not named, nor is its load of 30; seeds only for the scale's run.
    assert head == ("Measured in 2 runs on 2 CPUs (full): 13:06 to 13:37, world, scale: "
                    "3 round(s) per figure, the scale table 9 seeds; 15:20 to 15:26, bus, "
                    "learner: 5 round(s) per figure; load average 1-min during the runs "
                    "1.0-3.0).")
    assert meta["date"] == "13:06 to 15:26"
    _, _, alone = merged([merge_part("13:06", 3, 3, 1.0, "bus")])
    assert "parts" not in alone and markdown([], alone).startswith("Measured 13:06 on 2 CPUs")


def test_a_merged_record_merged_again_keeps_each_of_its_runs() -> None:
    from benchmarks.run_all import markdown, merged

    figures, extras, meta = merged([merge_part("13:06", 3, 9, 1.0, "recorder", "scale", "bus"),
                                    merge_part("15:14", 5, 5, 2.0, "bus")])
    record = {"meta": meta, "extras": extras, "figures": [f.to_dict() for f in figures]}
    figures, _, meta = merged([record, merge_part("16:00", 4, 4, 3.0, "world")])
    head = markdown(figures, meta).splitlines()[0]
    assert head == ("Measured in 3 runs on 2 CPUs (full): 13:06, recorder, scale: 3 round(s) "
                    "per figure, the scale table 9 seeds; 15:14, bus: 5 round(s) per figure; "
                    "16:00, world: 4 round(s) per figure; load average 1-min during the runs "
                    "1.0-4.0).")
    # Measured again, a run's last benchmark takes its run out of the record.
    figures, _, meta = merged([{"meta": meta, "extras": {},
                                "figures": [f.to_dict() for f in figures]},
                               merge_part("17:00", 2, 2, 0.5, "bus")])
    assert [run["date"] for run in meta["parts"]] == ["13:06", "16:00", "17:00"]
    assert (meta["load_min"], meta["load_max"]) == (0.5, 4.0)


def test_the_recorder_benchmark_output_is_read_past_the_scenarios_rates() -> None:
    # What `benchmarks.recorder --json` prints: the shipped scenarios' rates (a list), a row per
    # camera case, the live recorder's line. run_all failed on the list before.
    out = "\n".join([
        '[{"name": "paper", "messages": 4371, "peak_per_s": 1269}]',
        '{"camera_every": 0, "peak_per_s": 1502, "ratio_wall_median_of_pairs": 1.18}',
        '{"camera_every": 1, "peak_per_s": 1502, "ratio_wall_median_of_pairs": 0.8}',
        '{"target_per_s": 30040, "sent": 150200, "recorded": 150198, "dropped": 2,'
        ' "invalid": 0}',
    ])
    got = read_recorder(out)
    assert got.ratios == {0: 1.18, 1: 0.8} and got.bar == 1502.0 and got.lost == 2.0
    later = read_recorder('{"camera_every": 0, "peak_per_s": 1502, '
                          '"ratio_wall_median_of_pairs": 0.9}')  # --bar, no live recorder
    assert later.lost is None and later.ratios == {0: 0.9}


def test_scale_growth_is_taken_within_each_seed() -> None:
    from benchmarks.figures import _per_seed
    from benchmarks.scale import table

    def row(n: int, seed: int, per_round: float) -> dict[str, Any]:
        return {"robots": n, "placement": "shared", "seed": seed, "success": True,
                "wall_per_round_s": per_round, "wall_s": 1.0, "sim_s": 1.0, "sim_per_wall": 1.0,
                "cores": {}, "memory_mb": 1, "rounds": 1, "load": 0.0}

    # Seed 1 grows linearly (3 -> 24: x8), seed 2 not at all: mixing the seeds' rows would
    # pair seed 1's N=3 with seed 2's N=24 and give neither.
    rows = [row(3, 1, 1.0), row(24, 1, 8.0), row(3, 2, 4.0), row(24, 2, 4.0)]
    assert _per_seed(rows, [1, 2], "wall_per_round_s") == [1.0, 0.0]
    assert _per_seed(rows, [1, 2], "msgs_per_sim_s") is None  # no seed has that figure
    text = table(rows)
    assert "| shared | 1 | " in text and "| shared | 2 | " in text


def test_the_scale_table_runs_its_own_number_of_seeds_and_the_record_says_so() -> None:
    from pathlib import Path

    from benchmarks.figures import Runner, scale
    from benchmarks.run_all import markdown

    class Recording(Runner):
        """Runs nothing: writes one successful row per N for the seed it is asked for."""

        def __init__(self) -> None:
            super().__init__(Path("."), rounds=3, quick=False, scale_seeds=5)
            self.seeds: list[int] = []

        def program(self, module: str, *args: str, timeout: float = 3600) -> str:
            import json
            seed = int(args[args.index("--seed") + 1])
            self.seeds.append(seed)
            robots = [int(a) for a in args[args.index("--robots") + 1:args.index("--seed")]]
            Path(args[args.index("--json") + 1]).write_text(json.dumps([
                {"robots": n, "placement": "process", "seed": seed, "success": True,
                 "wall_per_round_s": float(n), "wall_s": 1.0, "sim_s": 1.0, "sim_per_wall": 1.0,
                 "cores": {}, "memory_mb": 1, "rounds": 1, "load": 0.0} for n in robots]))
            return ""

    runner = Recording()
    figures, _ = scale(runner)
    assert runner.seeds == [1, 2, 3, 4, 5]
    per_round = next(f for f in figures if f.name.startswith("growth of wall time per round"))
    assert per_round.values == [1.0] * 5  # wall time per round = N here: k = 1 in every seed
    meta = {"date": "d", "cpus": 2, "mode": "full", "rounds": 3, "scale_seeds": 5,
            "load_min": 0.0, "load_max": 1.0}
    assert "3 round(s) per figure, the scale table 5 seeds;" in markdown(figures, meta)
    assert "the scale table" not in markdown(figures, meta | {"scale_seeds": 3})


@pytest.mark.parametrize(("given", "said"), [("0", "must be at least 1, got 0"),
                                             ("nine", "must be a whole number, got 'nine'")])
def test_a_scale_seed_count_below_one_is_refused_before_anything_runs(
        given: str, said: str, capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks.run_all import main

    with pytest.raises(SystemExit) as exited:
        main(["--scale-seeds", given, "--no-docs"])
    assert exited.value.code == 2
    assert f"--scale-seeds: {said}" in capsys.readouterr().err
