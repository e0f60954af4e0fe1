"""The arbitrator: proper probabilities, the p_min floor, and learning from realised rewards."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from agents.learner.arbitrator import (
    ArbiterInputs,
    ArbiterStats,
    SourceStats,
    arbitrate,
)
from agents.learner.params import ArbiterParams

#: The draw itself: most tests weigh an RL action of any visit count (the rule that an untried
#: one does not overrule the GA has tests of its own, with the default parameters).
PARAMS = ArbiterParams(min_visits=0)
DEFAULTS = ArbiterParams()


def inputs(ga: float = 1.0, rl: float = 1.0, q: float = 0.0, visits: int = 0,
           stats: ArbiterStats | None = None) -> ArbiterInputs:
    return ArbiterInputs(ga, rl, q, visits, 0.9, stats or ArbiterStats())


def p_ga(i: ArbiterInputs, params: ArbiterParams = PARAMS) -> float:
    return arbitrate(i, params, np.random.default_rng(0)).p_ga


def test_probabilities_sum_to_one_and_respect_p_min() -> None:
    rng = np.random.default_rng(1)
    for _ in range(500):
        stats = ArbiterStats(SourceStats(int(rng.integers(0, 50)), float(rng.normal(0, 100))),
                             SourceStats(int(rng.integers(0, 50)), float(rng.normal(0, 100))),
                             SourceStats(int(rng.integers(0, 50)), float(abs(rng.normal(0, 9)))))
        ga, rl, q = rng.normal(0, 1e3, 3).tolist()
        i = inputs(ga, rl, q, int(rng.integers(0, 100)), stats)
        for params in (PARAMS, DEFAULTS):
            a = arbitrate(i, params, rng)
            assert a.p_ga + a.p_rl == pytest.approx(1.0)
            if (a.ga_value > 0) != (a.rl_value > 0):  # a predicted gain against a loss
                assert a.forced and a.p_ga == (1.0 if a.ga_value > 0 else 0.0)
            elif i.rl_visits < params.min_visits:  # an untried RL action: the GA
                assert a.forced and a.p_ga == 1.0
            else:
                assert not a.forced and params.p_min <= a.p_ga <= 1 - params.p_min
            assert a.choice in ("ga", "rl") and a.inputs == i


def test_an_untried_rl_action_never_overrules_the_ga_however_well_it_is_predicted() -> None:
    rng = np.random.default_rng(3)
    for visits in range(DEFAULTS.min_visits):
        a = arbitrate(inputs(ga=10.0, rl=40.0, visits=visits), DEFAULTS, rng)
        assert (a.choice, a.p_ga, a.forced) == ("ga", 1.0, True)
        assert a.rl_value > a.ga_value  # the values are still logged as they are


def test_a_tried_rl_action_is_drawn_as_before() -> None:
    tried = inputs(ga=10.0, rl=40.0, visits=DEFAULTS.min_visits)
    assert p_ga(tried, DEFAULTS) == pytest.approx(p_ga(tried, PARAMS))
    assert p_ga(tried, DEFAULTS) < 0.1


def test_an_untried_rl_action_is_still_taken_against_a_predicted_loss() -> None:
    a = arbitrate(inputs(ga=-5.0, rl=8.0, visits=0), DEFAULTS, np.random.default_rng(0))
    assert (a.choice, a.p_ga, a.forced) == ("rl", 0.0, True)


def test_extreme_inputs_hit_the_floor_not_zero() -> None:
    assert p_ga(inputs(ga=1e9, rl=1.0)) == pytest.approx(1 - PARAMS.p_min)
    assert p_ga(inputs(ga=-1e9, rl=-1.0)) == pytest.approx(PARAMS.p_min)
    assert p_ga(inputs(ga=3.0, rl=3.0)) == pytest.approx(0.5)


def test_better_prediction_gets_more_probability() -> None:
    assert p_ga(inputs(ga=2.0, rl=1.0)) > 0.5 > p_ga(inputs(ga=1.0, rl=2.0))


def test_shifts_toward_the_source_whose_estimates_hold_up() -> None:
    # Both estimate 1.0 per round; GA's rounds realise 5.0, RL's -1.0: GA's estimates run low.
    stats = ArbiterStats()
    before = p_ga(inputs(stats=stats))
    for _ in range(30):
        stats = stats.updated("ga", 5.0, PARAMS, 1.0).updated("rl", -1.0, PARAMS, 1.0)
    assert stats.ga.mean == pytest.approx(4.0) and stats.rl.mean == pytest.approx(-2.0)
    assert p_ga(inputs(stats=stats)) > before + 0.2
    flipped = ArbiterStats()
    for _ in range(30):
        flipped = flipped.updated("ga", -1.0, PARAMS, 1.0).updated("rl", 5.0, PARAMS, 1.0)
    assert p_ga(inputs(stats=flipped)) < before - 0.2


def test_a_record_of_easy_rounds_does_not_outvote_this_rounds_estimates() -> None:
    # GA was chosen on long open-floor pushes (estimate 30, realised 30), RL on short ones
    # round a corner (estimate 5, realised 5): both estimated exactly. Now RL's proposal is
    # estimated at 20 and GA's at 10; the record of mean rewards (30 against 5) used to pick GA.
    stats = ArbiterStats()
    for _ in range(20):
        stats = stats.updated("ga", 30.0, PARAMS, 30.0).updated("rl", 5.0, PARAMS, 5.0)
    assert p_ga(inputs(ga=10.0, rl=20.0, stats=stats)) < 0.1
    a = arbitrate(inputs(ga=10.0, rl=20.0, stats=stats), PARAMS, np.random.default_rng(0))
    assert (a.ga_estimate, a.rl_estimate) == (10.0, 20.0)
    assert a.estimate == (a.ga_estimate if a.choice == "ga" else a.rl_estimate)


def test_a_round_without_an_estimate_moves_only_the_scale() -> None:
    stats = ArbiterStats().updated("ga", 7.0, PARAMS)
    assert stats.ga.count == 0 and stats.rl.count == 0 and stats.scale.mean == 7.0


def test_q_counts_only_once_it_has_visits() -> None:
    unvisited = p_ga(inputs(ga=1.0, rl=1.0, q=100.0, visits=0))
    trusted = p_ga(inputs(ga=1.0, rl=1.0, q=100.0, visits=200))
    assert unvisited == pytest.approx(0.5) and trusted < 0.5


def test_choice_is_sampled_with_p_ga() -> None:
    i = inputs(ga=1.3, rl=1.0)
    p = p_ga(i)
    rng = np.random.default_rng(7)
    share = np.mean([arbitrate(i, PARAMS, rng).choice == "ga" for _ in range(20_000)])
    assert share == pytest.approx(p, abs=0.015)


def test_stats_running_means() -> None:
    s = SourceStats()
    for r in (1.0, 2.0, 3.0):
        s = s.updated(r, 0.1)
    assert s == SourceStats(3, 2.0)  # exact mean while 1/n > rate
    fast = dataclasses.replace(PARAMS, stats_rate=1.0)
    st = ArbiterStats().updated("ga", 4.0, fast, 1.0).updated("ga", -2.0, fast, 0.0)
    assert st.ga == SourceStats(2, -2.0) and st.rl == SourceStats() and st.scale.mean == 2.0
    assert ArbiterStats.from_dict({"ga": {"count": 2, "mean": -2.0}, "rl": {"count": 0, "mean": 0},
                                   "scale": {"count": 2, "mean": 2.0}}) == st


def test_a_round_that_never_pushed_counts_its_whole_estimate_against_its_source() -> None:
    stats = ArbiterStats().updated("ga", 12.0, PARAMS, estimate=10.0)  # ga record +2, scale 12
    failed = stats.failed("rl", PARAMS, estimate=15.0)
    assert (failed.rl.count, failed.rl.mean) == (1, -15.0)
    assert failed.ga == stats.ga and failed.scale == stats.scale
    # And the arbitrator then leans away from the source whose round failed.
    assert p_ga(inputs(ga=10.0, rl=10.0, stats=failed)) > p_ga(inputs(ga=10.0, rl=10.0,
                                                                       stats=stats))
