"""The genetic algorithm of §IV.B: 10 bits per robot, eq. 3 selection, eq. 4 fitness.

**Encoding.** Robot i's gene is 10 bits, most significant first: 5 bits of θ code then 5 bits of β
code (the paper's Fig. 4 order θ1 β1 θ2 β2 …), so the gene's integer is ``k = 32·θcode + βcode``.
β code b is the location ``β = b/32`` (the face middles are codes 0, 8, 16 and 24 for any box).
θ code c is a direction *relative to the inward normal* at β: ``offset = (c - 16)·cone/16``, i.e.
-60°…+56.25° in 3.75° steps with code 16 straight along the normal. Every chromosome is therefore
a feasible push (robots only push): with absolute directions two thirds of all genes would pull and
a random 3-robot individual would be fully feasible 1 time in 27, so the GA would spend its ten
individuals on nothing.

**Fitness** (eq. 4, DESIGN reading): ``F_n / ((1 + cos θ)² + ε_a) / (|Γ_n - Γ*| + ε_t) · S'`` with
θ the angle between the net force and the vector from the goal to the box, so a push at the goal
has cos θ = -1. Normalisation makes every term dimensionless and ε meaningful: ``F_n`` = |net
force| / (N·F_max) ∈ [0, 1], ``Γ_n`` = torque / (N·F_max·half-diagonal) ∈ [-1, 1], ``S_n`` =
spread area / area of the box grown by a robot radius (for 2 robots: spacing / that box's
diagonal). A force of zero has cos θ := 0 and fitness 0; a goal at the box centre has cos θ := 0.

Where this departs from the paper, and why (issue 13's review): the printed form with small
guards made the exhaustive optimum on 30/60-degree headings a formation whose pushes cancel to
half the robots' force (the box barely moves below a third of it). So ε_a and ε_t are larger
(params.GAParams says how much), the spread enters damped, ``S' = S_n / (S_n + s_0)`` (it still
refuses bunched robots, but no longer buys spread with force), and the torque term aims at
``Γ*``: zero, or, when the goal has an angle, the rotation still needed (DESIGN §4).
Contacts where no robot can stand (against a wall or an obstacle) contribute nothing, exactly like
an infeasible push: ``goal_lut`` takes a mask of usable β codes.

**Seeds.** ``evolve`` takes seed individuals for its first generation: the Q-learner's proposal
and the last strategy that paid off in this state. That is the paper's "RL expedites GA"; from a
random population the 50 generations reached a median 0.6 of the exhaustive optimum.

**Overlap.** Two robots whose standing points are under 2 radii apart (or share a β) cannot both be
there. Such chromosomes keep ``clash_penalty`` of their fitness (so the search can still climb out
of a population of them), and the returned best is repaired by moving the later robot to the
nearest free β code.

**Speed.** Everything that depends only on (box size, radius, N, cone) is a cached lookup table, so
a generation is one matmul (decode), two gathers and a dozen ufuncs over 10 numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.learner.params import BETA_BITS, THETA_BITS, GAParams
from world.geometry import (
    net_wrench,
    perimeter_point,
    robot_positions,
    spread_area,
    wrap_angle,
)

__all__ = ["CODES", "GAResult", "Tables", "beta_code", "decode", "encode", "evolve", "fitness",
           "genes_of", "goal_lut", "reference_fitness", "repair", "roulette", "tables"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
CODES = 1 << BETA_BITS  #: β codes (and θ codes) per robot
GENE_BITS = THETA_BITS + BETA_BITS
_TINY = 1e-12
_TABLE_MAX_ROBOTS = 3  # a full spread table has 32**N entries: 32 768 for three robots


def encode(theta_codes: IntArray, beta_codes: IntArray) -> IntArray:
    """Bits ``(..., 10·N)`` of θ codes and β codes ``(..., N)``, most significant bit first."""
    genes = (np.asarray(theta_codes) << BETA_BITS) | np.asarray(beta_codes)
    shifts = np.arange(GENE_BITS - 1, -1, -1)
    bits = (genes[..., None] >> shifts) & 1
    return np.asarray(bits.reshape(*bits.shape[:-2], -1), dtype=np.int64)


def decode(bits: IntArray, n_robots: int) -> tuple[IntArray, IntArray]:
    """θ codes and β codes ``(..., N)`` of chromosomes ``(..., 10·N)`` (a dot product)."""
    weights = 1 << np.arange(GENE_BITS - 1, -1, -1)
    genes = np.asarray(bits).reshape(*np.shape(bits)[:-1], n_robots, GENE_BITS) @ weights
    return genes >> BETA_BITS, genes & (CODES - 1)


@dataclass(frozen=True, eq=False)
class Tables:
    """Lookup tables for one (box size, robot radius, N, push cone, clash penalty)."""

    n_robots: int
    theta: FloatArray  #: (1024,) box-frame direction of gene k
    beta: FloatArray  #: (1024,) location of gene k
    wrench: FloatArray  #: (1024, 3) one robot's (fx, fy)/N and torque/(N·half-diagonal), unit force
    clash: NDArray[np.bool_]  #: (32, 32) two β codes cannot both be occupied
    weights: IntArray  #: (10·N, N or N+1) decode genes (and the β-combination index) in one matmul
    spread: FloatArray | None  #: (32**N,) S_n x clash factor per β combination, for small N
    cross: FloatArray  #: (32, 32) x_i·y_j - x_j·y_i of standing points, for the shoelace
    distance: FloatArray  #: (32, 32) standing-point distance / diagonal, for two robots
    spread_norm: float
    half_diagonal: float
    clash_penalty: float
    size: tuple[float, float] = (1.0, 1.0)
    push_cone: float = math.pi / 3


@functools.lru_cache(maxsize=32)
def tables(size: tuple[float, float], radius: float, n_robots: int, push_cone: float,
           clash_penalty: float) -> Tables:
    """Build (once per argument set) the lookup tables that make a generation cheap."""
    genes = np.arange(CODES * CODES)
    beta = (genes & (CODES - 1)) / CODES
    _, normals = perimeter_point(beta, size)
    half = CODES // 2
    theta = wrap_angle(np.arctan2(-normals[:, 1], -normals[:, 0]) + (
        (genes >> BETA_BITS) - half) * (push_cone / half))
    half_diag = max(0.5 * math.hypot(*size), _TINY)
    force, torque = net_wrench(beta[:, None], theta[:, None], size, 1.0, push_cone)
    wrench = np.column_stack([force / n_robots, torque / (n_robots * half_diag)])
    stand = robot_positions(np.arange(CODES) / CODES, size, radius)
    gap = np.linalg.norm(stand[:, None, :] - stand[None, :, :], axis=-1)
    clash = (gap < 2.0 * radius - 1e-9) | np.eye(CODES, dtype=bool)
    grown = (size[0] + 2 * radius, size[1] + 2 * radius)
    norm = grown[0] * grown[1] if n_robots >= 3 else math.hypot(*grown)
    t = Tables(n_robots, theta, beta, wrench, clash, _weights(n_robots), None,
               stand[:, None, 0] * stand[None, :, 1] - stand[None, :, 0] * stand[:, None, 1],
               gap / max(math.hypot(*grown), _TINY), max(norm, _TINY), half_diag, clash_penalty,
               size, push_cone)
    if n_robots <= _TABLE_MAX_ROBOTS:
        combos = np.indices((CODES,) * n_robots).reshape(n_robots, -1).T
        t = dataclasses.replace(t, spread=_spread(t, combos))
    for value in vars(t).values():  # the tables are cached and shared: make them read-only
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return t


def _weights(n_robots: int) -> IntArray:
    """Columns: each robot's 10-bit gene, then (for small N) the index of its β combination."""
    cols = n_robots + (1 if n_robots <= _TABLE_MAX_ROBOTS else 0)
    w = np.zeros((GENE_BITS * n_robots, cols), dtype=np.int64)
    place = 1 << np.arange(GENE_BITS - 1, -1, -1)
    for i in range(n_robots):
        w[GENE_BITS * i:GENE_BITS * (i + 1), i] = place
        if cols > n_robots:
            scale = CODES ** (n_robots - 1 - i)
            w[GENE_BITS * i + THETA_BITS:GENE_BITS * (i + 1), n_robots] = place[THETA_BITS:] * scale
    return w


def _spread(t: Tables, beta_codes: IntArray) -> FloatArray:
    """S_n x clash factor for β codes ``(P, N)``: the shoelace over sorted standing points."""
    n = beta_codes.shape[1]
    if n == 2:
        s = t.distance[beta_codes[:, 0], beta_codes[:, 1]]
    else:
        b = np.sort(beta_codes, axis=1)
        s = np.abs(t.cross[b, np.roll(b, -1, axis=1)].sum(axis=1)) * (0.5 / t.spread_norm)
    pairs = np.array(list(itertools.combinations(range(n), 2)))
    bad = t.clash[beta_codes[:, pairs[:, 0]], beta_codes[:, pairs[:, 1]]].any(axis=1)
    return np.asarray(np.where(bad, s * t.clash_penalty, s))


def goal_lut(t: Tables, toward: FloatArray, force_on: bool, torque_target: float = 0.0,
             usable: NDArray[np.bool_] | None = None) -> FloatArray:
    """Per-gene rows (force along ``toward``, across it, torque - target/N), normalised.

    Built once per decision. Shape (3, 1024): transposed so that one ``take`` gathers all robots
    of all individuals. Every individual has N genes, so subtracting ``torque_target``/N from each
    gene's torque makes the summed row ``Γ_n - Γ*``. Genes whose β code is not ``usable`` (32
    flags; no robot can stand there) push nothing.
    """
    dx, dy = float(toward[0]), float(toward[1])
    rot = np.array([[dx, -dy, 0.0], [dy, dx, 0.0], [0.0, 0.0, 1.0]])
    lut = (t.wrench @ rot).T if force_on else np.zeros((3, len(t.wrench)))
    if usable is not None:
        lut = lut * np.asarray(usable, dtype=np.float64)[np.arange(len(t.wrench)) & (CODES - 1)]
    lut[2] -= torque_target / t.n_robots
    return np.ascontiguousarray(lut)


def beta_code(beta: float) -> int:
    """The β code nearest to the contact ``beta`` (any real: it wraps round the perimeter)."""
    return round(beta % 1.0 * CODES) % CODES


def genes_of(t: Tables, theta: FloatArray, beta: FloatArray) -> tuple[int, ...]:
    """The genes nearest to pushes ``theta`` at ``beta`` (box frame): a formation as a seed."""
    b = np.rint(np.mod(np.asarray(beta, dtype=np.float64), 1.0) * CODES).astype(np.int64) % CODES
    _, normals = perimeter_point(b / CODES, t.size)
    inward = np.arctan2(-normals[:, 1], -normals[:, 0])
    half = CODES // 2
    offset = wrap_angle(np.asarray(theta, dtype=np.float64) - inward) * (half / t.push_cone)
    c = np.clip(np.rint(offset).astype(np.int64) + half, 0, CODES - 1)
    return tuple(int(g) for g in (c << BETA_BITS) | b)


def fitness(t: Tables, lut: FloatArray, codes: IntArray, params: GAParams) -> FloatArray:
    """Eq. 4 for decoded ``codes`` (P, N[+1]) and the decision's ``lut`` (:func:`goal_lut`)."""
    n, cols = t.n_robots, codes.T
    # Bound methods instead of np.* wrappers: on 10 numbers the dispatch is most of the cost.
    along, across, torque = lut.take(cols[:n], axis=1).sum(axis=1)
    force = np.hypot(along, across)
    misalign = (force - along) / (force + _TINY)  # 1 + cos θ, θ from the goal→box vector
    spread = t.spread.take(cols[n]) if t.spread is not None else _spread(t, codes & (CODES - 1))
    spread = spread / (spread + params.spread_damping) if params.spread_damping else spread
    return np.asarray(force * spread / ((misalign * misalign + params.eps_align)
                                        * (np.abs(torque) + params.eps_torque)))


def roulette(fit: FloatArray, u: FloatArray) -> NDArray[np.intp]:
    """Eq. 3: pick index i with probability fit[i]/Σfit for each uniform draw in ``u``.

    ``fit`` must be non-negative; if it sums to zero (or is not finite) the pick is uniform.
    """
    cum = fit.cumsum()
    total = float(cum[-1])
    if not 0.0 < total < math.inf:
        return np.asarray((u * len(fit)).astype(np.intp))
    cum[-1] = math.inf  # u·total may round up to total: never index past the last member
    return np.asarray(cum.searchsorted(u * total, side="right"))


@dataclass(frozen=True)
class GAResult:
    """The best chromosome found, as per-robot genes ``k = 32·θcode + βcode``."""

    genes: tuple[int, ...]
    fitness: float
    generations: int  #: generations bred (0 if the first population met the threshold)
    history: tuple[float, ...]  #: best fitness of each evaluated generation
    repaired: bool  #: the best overlapped and was moved apart


@dataclass(frozen=True)
class _Draws:
    """Every random number of one run, drawn up front (one call each, not one per generation)."""

    pop: IntArray  #: (P, L) the first generation
    u: FloatArray  #: (G, P) roulette draws
    cross: IntArray  #: (G, P, L) crossover masks: a pair's two rows share one single-point cut
    flips: IntArray  #: (G, P, L) mutation: one bit in m·P members (never in the elite rows)


def _draw(rng: np.random.Generator, params: GAParams, n_bits: int) -> tuple[_Draws, IntArray]:
    """All of a run's randomness from one ``rng.random`` call (integers come from scaling)."""
    size, gens, elite = params.population, params.generations, params.elite
    n_pairs = min(round(params.crossover_fraction * size / 2), (size - elite) // 2)
    n_mut = round(params.mutation_rate * (size - elite))
    sizes = (size * n_bits, gens * size, gens * n_pairs, gens * (size - elite), gens * n_mut)
    flat, ends = rng.random(sum(sizes)), np.cumsum((0, *sizes)).tolist()
    pop, u, cut, order, bit = (flat[ends[i]:ends[i + 1]] for i in range(5))
    # Crossover: pair rows swap their bits from a shared cut point on; survivors' cut is n_bits.
    cuts = np.full((gens, size), n_bits)
    cuts[:, 0:2 * n_pairs:2] = cuts[:, 1:2 * n_pairs:2] = (
        cut * (n_bits - 1)).astype(np.int64).reshape(gens, n_pairs) + 1
    cross = (np.arange(n_bits) >= cuts[..., None]).astype(np.int64)
    # Mutation: n_mut distinct members per generation (never the elite rows) flip one bit each.
    members = order.reshape(gens, size - elite).argsort(axis=1)[:, :n_mut]
    flips = np.zeros(gens * size * n_bits, dtype=np.int64)
    flips[((np.arange(gens)[:, None] * size + members) * n_bits
           + (bit * n_bits).astype(np.int64).reshape(gens, n_mut)).ravel()] = 1
    partner = np.arange(size)  # row 2j pairs with 2j+1; survivors pair with themselves
    partner[0:2 * n_pairs:2] += 1
    partner[1:2 * n_pairs:2] -= 1
    return _Draws((pop < 0.5).astype(np.int64).reshape(size, n_bits), u.reshape(gens, size),
                  cross, flips.reshape(gens, size, n_bits)), partner


def evolve(t: Tables, lut: FloatArray, params: GAParams, rng: np.random.Generator,
           seeds: Sequence[Sequence[int]] = ()) -> GAResult:
    """Run the GA of §IV.B (selection, crossover, mutation, elitism) to the threshold or the cap.

    ``seeds`` (per-robot genes, at most a population's worth) replace the first random members.
    """
    draws, partner = _draw(rng, params, GENE_BITS * t.n_robots)
    pop, elite, history = draws.pop, params.elite, []
    for row, genes in enumerate(list(seeds)[:params.population]):
        seed = np.asarray(genes, dtype=np.int64)
        pop[row] = encode(seed >> BETA_BITS, seed & (CODES - 1))
    for g in range(params.generations + 1):
        codes = pop @ t.weights
        fit = fitness(t, lut, codes, params)
        best = int(fit.argmax())
        history.append(float(fit[best]))
        if history[-1] >= params.fitness_threshold or g == params.generations:
            break
        # Roulette picks the parents (rows 0..2n) and survivors; the last rows keep the elite.
        pick = roulette(fit, draws.u[g])
        if elite:
            pick[-elite:] = best if elite == 1 else np.argsort(fit)[-elite:]
        new = pop.take(pick, axis=0)
        # Single-point crossover and mutation in one pass: swap the masked bits with the partner.
        new ^= ((new ^ new.take(partner, axis=0)) & draws.cross[g]) ^ draws.flips[g]
        pop = new
    genes, repaired = repair(t, codes[best, :t.n_robots])
    value = history[-1] if not repaired else float(
        fitness(t, lut, _codes_of(t, genes), params)[0])
    return GAResult(genes, value, g, tuple(history), repaired)


def _codes_of(t: Tables, genes: tuple[int, ...]) -> IntArray:
    """The decoded-codes row (genes, then the β-combination index) of one individual."""
    bits = encode(np.array(genes) >> BETA_BITS, np.array(genes) & (CODES - 1))
    return np.asarray(bits[None, :] @ t.weights)


def repair(t: Tables, genes: IntArray | tuple[int, ...]) -> tuple[tuple[int, ...], bool]:
    """Move each robot that overlaps an earlier one to the nearest free β code (θ code kept)."""
    clash = t.clash
    placed: list[int] = []
    out: list[int] = []
    for gene in (int(g) for g in genes):
        b = gene & (CODES - 1)
        for step in (0, *itertools.chain.from_iterable((d, -d) for d in range(1, CODES))):
            cand = (b + step) % CODES
            if not any(clash[cand, p] for p in placed):
                b = cand
                break
        placed.append(b)
        out.append((gene & ~(CODES - 1)) | b)
    return tuple(out), tuple(out) != tuple(int(g) for g in genes)


def reference_fitness(beta: FloatArray, theta: FloatArray, size: tuple[float, float],
                      radius: float, max_force: float, toward: FloatArray, params: GAParams,
                      push_cone: float, torque_target: float = 0.0) -> FloatArray:
    """Eq. 4 straight from :mod:`world.geometry` for (β, θ) of shape (P, N): the slow baseline.

    Independent of the lookup tables (tests compare the two). Infeasible pushes contribute
    nothing (geometry's rule), so this also scores pushes the encoding cannot express.
    """
    n = beta.shape[-1]
    force, torque = net_wrench(beta, theta, size, max_force, push_cone)
    f_norm = max(n * max_force, _TINY)
    f = np.linalg.norm(force, axis=-1) / f_norm
    along = force @ np.asarray(toward, dtype=np.float64) / f_norm
    t_n = np.abs(torque / (f_norm * max(0.5 * math.hypot(*size), _TINY)) - torque_target)
    grown = (size[0] + 2 * radius, size[1] + 2 * radius)
    norm = grown[0] * grown[1] if n >= 3 else math.hypot(*grown)
    s = spread_area(beta, size, radius) / max(norm, _TINY)
    stand = robot_positions(beta, size, radius)
    gap = np.linalg.norm(stand[..., :, None, :] - stand[..., None, :, :], axis=-1)
    upper = np.triu(np.ones((n, n), dtype=bool), 1)
    bad = ((gap < 2.0 * radius - 1e-9) | (gap < 1e-9))[..., upper].any(axis=-1)
    misalign = (f - along) / (f + _TINY)
    s = np.where(bad, s * params.clash_penalty, s)  # the clash factor scales S, as in the tables
    s = s / (s + params.spread_damping) if params.spread_damping else s
    return np.asarray(f / (misalign**2 + params.eps_align) / (t_n + params.eps_torque) * s)
