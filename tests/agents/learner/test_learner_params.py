"""Parameters: validated on construction, JSON round trip."""

from __future__ import annotations

import json

import pytest

from agents.learner.params import GAParams, LearnerParams, QParams


def test_round_trip_through_json() -> None:
    p = LearnerParams(ga=GAParams(generations=20), q=QParams(n_bins=8))
    assert LearnerParams.from_dict(json.loads(json.dumps(p.to_dict()))) == p


@pytest.mark.parametrize("build", [
    lambda: GAParams(population=1), lambda: GAParams(elite=10), lambda: GAParams(eps_align=0),
    lambda: QParams(learning_rate=0), lambda: QParams(discount=1.0),
    lambda: LearnerParams(push_cone=2.0),
])
def test_bad_values_fail_at_construction(build: object) -> None:
    with pytest.raises(ValueError):
        build()  # type: ignore[operator]


def test_every_flat_parameter_reads_back_as_it_was() -> None:
    # A replaced learner is started with the recorded run's flat parameters (boxpush replay):
    # each must parse back to itself, tuples of numbers too ("push.lengths=3.0,5.0,8.0,12.0").
    from agents.learner.params import LearnerParams, flat_params, with_overrides
    params = LearnerParams()
    flat = flat_params(params)
    assert flat["push.lengths"] == "3.0,5.0,8.0,12.0"
    assert with_overrides(params, flat) == params
    assert with_overrides(params, {"push.lengths": "[3.0, 8.0]"}).push.lengths == (3.0, 8.0)
