"""The GA: encoding, eq. 3 selection, eq. 4 fitness, evolution, overlap repair."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agents.learner import ga
from agents.learner.params import GAParams
from world.geometry import DEFAULT_PUSH_CONE, feasible, robot_positions

CONE = DEFAULT_PUSH_CONE
PARAMS = GAParams()
GEOMETRIES = [((60.0, 40.0), 10.0), ((40.0, 40.0), 5.0), ((100.0, 20.0), 8.0), ((30.0, 80.0), 0.0)]


def tables(size: tuple[float, float] = (60.0, 40.0), radius: float = 10.0, n: int = 3) -> ga.Tables:
    return ga.tables(size, radius, n, CONE, PARAMS.clash_penalty)


def unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def test_decode_encode_round_trip_for_every_code() -> None:
    codes = np.arange(ga.CODES)
    theta, beta = np.meshgrid(codes, codes, indexing="ij")
    theta, beta = theta.reshape(-1, 1), beta.reshape(-1, 1)
    # robot 1 sweeps every (θ, β) pair; robots 0 and 2 hold other codes to catch bleeding bits
    th = np.hstack([31 - theta, theta, np.full_like(theta, 7)])
    be = np.hstack([beta[::-1], beta, np.full_like(beta, 19)])
    bits = ga.encode(th, be)
    assert bits.shape == (ga.CODES**2, 30) and set(np.unique(bits)) <= {0, 1}
    back_t, back_b = ga.decode(bits, 3)
    assert np.array_equal(back_t, th) and np.array_equal(back_b, be)
    random_bits = np.random.default_rng(0).integers(0, 2, (500, 30))
    assert np.array_equal(ga.encode(*ga.decode(random_bits, 3)), random_bits)


def test_bits_are_theta_then_beta_msb_first() -> None:
    # θ code 16 (along the normal) = 10000, β code 8 (middle of the +y face) = 01000
    bits = np.array([[1, 0, 0, 0, 0, 0, 1, 0, 0, 0] * 2])
    theta, beta = ga.decode(bits, 2)
    assert theta.tolist() == [[16, 16]] and beta.tolist() == [[8, 8]]
    t = tables(n=2)
    gene = 16 * ga.CODES + 8
    assert t.beta[gene] == 0.25
    assert t.theta[gene] == pytest.approx(-math.pi / 2)  # pushes straight into the +y face


@pytest.mark.parametrize(("size", "radius"), GEOMETRIES)
def test_every_gene_is_a_feasible_push(size: tuple[float, float], radius: float) -> None:
    t = tables(size, radius)
    assert feasible(t.beta, t.theta, size, CONE).all()
    assert np.all((t.theta >= -math.pi) & (t.theta < math.pi))


def test_roulette_matches_eq3_frequencies() -> None:
    fit = np.array([1.0, 2.0, 3.0, 4.0, 0.0, 10.0])
    draws = 200_000
    picks = ga.roulette(fit, np.random.default_rng(42).random(draws))
    freq = np.bincount(picks, minlength=len(fit)) / draws
    expected = fit / fit.sum()
    sigma = np.sqrt(expected * (1 - expected) / draws)
    assert np.all(np.abs(freq - expected) <= 5 * sigma + 1e-12)
    assert freq[4] == 0.0  # zero fitness is never selected


def test_roulette_is_uniform_when_all_fitness_is_zero_and_never_out_of_range() -> None:
    picks = ga.roulette(np.zeros(4), np.random.default_rng(1).random(40_000))
    assert np.allclose(np.bincount(picks, minlength=4) / 40_000, 0.25, atol=0.01)
    edge = ga.roulette(np.array([1.0, 1e-300]), np.array([0.0, 1.0 - 1e-16]))
    assert edge.max() <= 1


def formation_fitness(size: tuple[float, float], radius: float, beta: list[float],
                      theta: list[float], toward: np.ndarray) -> float:
    return float(ga.reference_fitness(np.array([beta]), np.array([theta]), size, radius, 5.0,
                                      toward, PARAMS, CONE)[0])


@pytest.mark.parametrize(("size", "radius"), GEOMETRIES)
def test_aligned_push_outscores_misaligned(size: tuple[float, float], radius: float) -> None:
    w, h = size
    per = 2 * (w + h)
    # A symmetric push along +x with no torque: one robot at the middle of the -x face pushing
    # +x, two at x = -w/4 on the +y and -y faces pushing 60° down and up (collinear robots would
    # have no spread, and eq. 4 scores them 0).
    beta = [(h / 2 + 3 * w / 4) / per, 0.5, (h / 2 + w + h + w / 4) / per]
    theta = [-math.pi / 3, 0.0, math.pi / 3]
    aligned = formation_fitness(size, radius, beta, theta, unit(0.0))
    assert aligned > 0.0
    for off in (math.radians(20), math.radians(45), math.pi / 2, math.pi):
        assert aligned > formation_fitness(size, radius, beta, theta, unit(off))
        assert aligned > formation_fitness(size, radius, beta, theta, unit(-off))
    # the same robots pushing 30° off the goal direction score lower too
    skew = formation_fitness(size, radius, beta, [t + math.radians(30) for t in theta], unit(0.0))
    assert aligned > skew


def test_lut_fitness_equals_reference_fitness() -> None:
    rng = np.random.default_rng(3)
    for n in (2, 3, 4, 5):  # 4 and 5 take the table-free spread path
        for size, radius in GEOMETRIES:
            t = tables(size, radius, n)
            toward = unit(rng.uniform(-math.pi, math.pi))
            codes = rng.integers(0, 2, (64, 10 * n)) @ t.weights
            genes = codes[:, :n]
            fast = ga.fitness(t, ga.goal_lut(t, toward, True), codes, PARAMS)
            slow = ga.reference_fitness(t.beta[genes], t.theta[genes], size, radius, 7.0,
                                        toward, PARAMS, CONE)
            np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12)


def test_fitness_is_finite_on_random_inputs() -> None:
    rng = np.random.default_rng(5)
    for _ in range(40):
        size = (float(rng.uniform(1, 200)), float(rng.uniform(1, 200)))
        radius, n = float(rng.uniform(0, 50)), int(rng.integers(2, 6))
        t = ga.tables(size, radius, n, CONE, PARAMS.clash_penalty)
        toward = rng.normal(size=2)
        toward /= np.linalg.norm(toward)
        fit = ga.fitness(t, ga.goal_lut(t, toward, True), rng.integers(0, 2, (10, 10 * n))
                         @ t.weights, PARAMS)
        assert np.isfinite(fit).all() and (fit >= 0).all()


@pytest.mark.parametrize("case", ["zero force", "goal at centre", "huge robots"])
def test_evolve_is_finite_on_degenerate_inputs(case: str) -> None:
    radius = 500.0 if case == "huge robots" else 10.0
    t = tables(radius=radius)
    toward = np.zeros(2) if case == "goal at centre" else unit(1.0)
    result = ga.evolve(t, ga.goal_lut(t, toward, case != "zero force"), PARAMS,
                       np.random.default_rng(0))
    assert math.isfinite(result.fitness) and all(map(math.isfinite, result.history))
    if case == "zero force":
        assert result.fitness == 0.0


def test_reference_fitness_is_zero_when_every_push_pulls_or_force_is_zero() -> None:
    size = (60.0, 40.0)
    beta = np.array([[0.0, 0.5, 0.25]])  # +x, -x, +y face middles
    pulls = np.array([[0.0, math.pi, math.pi / 2]])  # each along its outward normal
    for force in (5.0, 0.0):
        fit = ga.reference_fitness(beta, pulls, size, 10.0, force, unit(0.3), PARAMS, CONE)
        assert np.isfinite(fit).all() and fit[0] == 0.0
    assert np.isfinite(ga.reference_fitness(beta, pulls * 0, size, 10.0, 0.0, np.zeros(2),
                                            PARAMS, CONE)).all()


def test_ga_improves_fitness_over_generations_on_average() -> None:
    t = tables()
    best_at: dict[int, list[float]] = {0: [], 10: [], 50: []}
    for seed in range(30):
        lut = ga.goal_lut(t, unit(np.random.default_rng(100 + seed).uniform(-3, 3)), True)
        result = ga.evolve(t, lut, PARAMS, np.random.default_rng(seed))
        assert all(b >= a for a, b in zip(result.history, result.history[1:], strict=False))
        for g in best_at:
            best_at[g].append(result.history[g] / result.history[-1])
    assert np.mean(best_at[0]) < np.mean(best_at[10]) < np.mean(best_at[50]) == 1.0
    assert np.mean(best_at[0]) < 0.5


def test_threshold_stops_early_and_cap_is_respected() -> None:
    t = tables()
    lut = ga.goal_lut(t, unit(0.0), True)
    early = ga.evolve(t, lut, dataclasses.replace(PARAMS, fitness_threshold=0.0),
                      np.random.default_rng(0))
    assert early.generations == 0 and len(early.history) == 1
    capped = ga.evolve(t, lut, dataclasses.replace(PARAMS, generations=7),
                       np.random.default_rng(0))
    assert capped.generations == 7 and len(capped.history) == 8


def test_evolve_is_deterministic_for_a_seed() -> None:
    t = tables()
    lut = ga.goal_lut(t, unit(2.0), True)
    a, b = (ga.evolve(t, lut, PARAMS, np.random.default_rng(9)) for _ in range(2))
    assert a == b


def test_repair_separates_overlapping_robots() -> None:
    t = tables()
    genes = (16 * 32 + 16, 5 * 32 + 16, 16 * 32 + 17)  # same β twice, a third right beside
    fixed, repaired = ga.repair(t, genes)
    assert repaired
    assert [g >> 5 for g in fixed] == [16, 5, 16]  # θ codes are kept
    stand = robot_positions(np.array([g & 31 for g in fixed]) / 32, (60.0, 40.0), 10.0)
    gaps = [np.linalg.norm(stand[i] - stand[j]) for i in range(3) for j in range(i)]
    assert min(gaps) >= 20.0 - 1e-9
    assert ga.repair(t, fixed) == (fixed, False)


def test_evolved_best_never_overlaps_in_the_default_geometry() -> None:
    t = tables()
    for seed in range(20):
        lut = ga.goal_lut(t, unit(seed * 0.3), True)
        genes = ga.evolve(t, lut, PARAMS, np.random.default_rng(seed)).genes
        b = [g & 31 for g in genes]
        assert not any(t.clash[b[i], b[j]] for i in range(3) for j in range(i))
