"""The seed paper's binary-coded genetic algorithm (Section IV, Fig. 5), read top to bottom.

Choices the paper leaves open, as options with the defaults used here:

* ``bits`` = 10 per gene (12 genes: Kp_1..6, Kd_1..6): a resolution of 1/1023 of each range,
  finer than the 4 significant digits the paper reports for its gains.
* ``decoding`` = ``"linear"``: gene value ``lo + (hi - lo) * int / (2^bits - 1)`` within the
  Table I bounds, as the paper says ("decoded linearly"); ``"log"`` decodes in log10 instead.
* ``mutation`` = ``"chromosome"`` with ``mutation_rate`` = 0.10: each offspring chromosome is
  mutated with probability 10 % by flipping one bit at a uniformly random point (the paper's
  "alternation of the gene ... with the mutation point determined uniformly at random");
  ``"bit"`` flips every bit independently with that probability instead.
* ``crossover`` = ``"single_point"`` with ``crossover_rate`` = 0.9 (Goldberg's simple GA);
  ``"uniform"`` is the alternative.
* ``selection`` = ``"roulette"``: fitness-proportional reproduction with fitness
  ``1 / cost`` (costs are positive; lower cost, higher fitness); ``"tournament"`` (size 2).
* survivors: the fittest ``population`` of parents and offspring together ("the algorithm
  maintains a constant size of generation by selecting the fittest chromosomes from parents
  and offsprings"), which is elitist.

One generation evaluates ``population`` chromosomes as one batch: the initial population is
generation 1, so the paper's 30 generations of 100 cost 3000 episodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stewart_env.gains import TABLE1_BOX, GainBox, gains_to_action

from .base import RunState, Tuner
from .constraint import ranked

__all__ = ["GeneticAlgorithm", "encode", "decode", "mutate", "crossover", "select"]


def _bounds(box: GainBox | None = None) -> tuple[np.ndarray, np.ndarray]:
    b = TABLE1_BOX if box is None else box
    lo = np.array([b.kp_bounds[0]] * 6 + [b.kd_bounds[0]] * 6)
    hi = np.array([b.kp_bounds[1]] * 6 + [b.kd_bounds[1]] * 6)
    return lo, hi


def decode(chromosomes: np.ndarray, bits: int, decoding: str = "linear", box: GainBox | None = None) -> np.ndarray:
    """Gains (n, 12) = ``[Kp_1..6, Kd_1..6]`` from bit arrays (n, 12 * bits), most significant
    first, in the gain box (default Table I's)."""
    c = np.asarray(chromosomes, dtype=np.int64)
    n = c.shape[0]
    weights = 2 ** np.arange(bits - 1, -1, -1, dtype=np.int64)
    ints = c.reshape(n, 12, bits) @ weights
    frac = ints / (2**bits - 1)
    lo, hi = _bounds(box)
    if decoding == "linear":
        return lo + frac * (hi - lo)
    if decoding == "log":
        return 10 ** (np.log10(lo) + frac * (np.log10(hi) - np.log10(lo)))
    raise ValueError(f"decoding must be 'linear' or 'log', got {decoding!r}")


def encode(gains: np.ndarray, bits: int, decoding: str = "linear", box: GainBox | None = None) -> np.ndarray:
    """Nearest chromosomes (n, 12 * bits) for gains (n, 12) in the gain box (default Table I's)."""
    g = np.atleast_2d(np.asarray(gains, dtype=float))
    lo, hi = _bounds(box)
    if decoding == "linear":
        frac = (g - lo) / (hi - lo)
    else:
        frac = (np.log10(g) - np.log10(lo)) / (np.log10(hi) - np.log10(lo))
    ints = np.rint(np.clip(frac, 0, 1) * (2**bits - 1)).astype(np.int64)
    out = (ints[..., None] >> np.arange(bits - 1, -1, -1)) & 1
    return out.reshape(g.shape[0], 12 * bits).astype(np.int8)


def select(costs: np.ndarray, n: int, rng: np.random.Generator, method: str = "roulette") -> np.ndarray:
    """Indices of ``n`` parents chosen by fitness (lower cost is fitter)."""
    costs = np.asarray(costs, dtype=float)
    if method == "roulette":
        fit = 1.0 / np.maximum(costs, 1e-12)
        return rng.choice(costs.size, size=n, p=fit / fit.sum())
    if method == "tournament":
        a, b = rng.integers(0, costs.size, (2, n))
        return np.where(costs[a] <= costs[b], a, b)
    raise ValueError(f"selection must be 'roulette' or 'tournament', got {method!r}")


def crossover(parents: np.ndarray, rng: np.random.Generator, rate: float, method: str = "single_point") -> np.ndarray:
    """Offspring from consecutive pairs of parents (an even count)."""
    kids = parents.copy()
    n, L = parents.shape
    for i in range(0, n - 1, 2):
        if rng.random() >= rate:
            continue
        if method == "single_point":
            cut = rng.integers(1, L)
            kids[i, cut:], kids[i + 1, cut:] = parents[i + 1, cut:], parents[i, cut:]
        elif method == "uniform":
            m = rng.random(L) < 0.5
            kids[i, m], kids[i + 1, m] = parents[i + 1, m], parents[i, m]
        else:
            raise ValueError(f"crossover must be 'single_point' or 'uniform', got {method!r}")
    return kids


def mutate(chromosomes: np.ndarray, rng: np.random.Generator, rate: float, method: str = "chromosome") -> np.ndarray:
    """Flip bits: one random bit in a fraction ``rate`` of chromosomes, or every bit with ``rate``."""
    out = chromosomes.copy()
    n, L = out.shape
    if method == "chromosome":
        hit = np.flatnonzero(rng.random(n) < rate)
        out[hit, rng.integers(0, L, hit.size)] ^= 1
    elif method == "bit":
        out ^= (rng.random((n, L)) < rate).astype(out.dtype)
    else:
        raise ValueError(f"mutation must be 'chromosome' or 'bit', got {method!r}")
    return out


@dataclass
class _GAState:
    rng: np.random.Generator
    population: np.ndarray | None = None
    costs: np.ndarray | None = None
    generation: int = 0


class GeneticAlgorithm(Tuner):
    """Binary GA: roulette reproduction, crossover, mutation, (mu + lambda) survivors."""

    name = "ga"
    selects = True
    defaults = dict(
        population=100, bits=10, decoding="linear", mutation="chromosome", mutation_rate=0.10,
        crossover="single_point", crossover_rate=0.9, selection="roulette",
    )  # fmt: skip

    def init_state(self, seed: int, budget: int) -> _GAState:
        if self.config["population"] < 2 or self.config["population"] % 2:
            raise ValueError(f"population must be an even number >= 2, got {self.config['population']}")
        return _GAState(rng=np.random.default_rng(np.random.SeedSequence([seed, 1])))

    takes_constraint = True

    def _evaluate(self, chromosomes: np.ndarray, state: RunState, evaluator) -> np.ndarray:
        """The chromosomes' costs, or with the ``constraint`` option their Deb keys (Deb 2000:
        feasible by cost, before infeasible by violation), which the selection and the survivors
        then rank."""
        c = self.config
        gains = decode(chromosomes, c["bits"], c["decoding"], evaluator.gain_box)
        actions = gains_to_action(gains[:, :6], gains[:, 6:], evaluator.gain_box).astype(float)
        costs, infos = evaluator.evaluate(actions)
        infos, keys = ranked(evaluator, actions, costs, infos)
        state.record(costs, actions, infos, state.wall_time_s, keys=keys)
        return costs if keys is None else keys

    def iterate(self, state: RunState, evaluator, budget: int) -> None:
        c, g = self.config, state.algo
        n = min(c["population"], budget - state.episodes)
        if g.population is None:  # generation 1: a random population
            pop = g.rng.integers(0, 2, (n, 12 * c["bits"]), dtype=np.int8)
            g.population, g.costs = pop, self._evaluate(pop, state, evaluator)
            g.generation = 1
            return
        n -= n % 2
        if n < 2:
            state.done = True
            return
        # constrained: Deb's rules need a comparison, so a binary tournament on the Deb keys
        method = "tournament" if self.constrained else c["selection"]
        parents = g.population[select(g.costs, n, g.rng, method)]
        kids = mutate(crossover(parents, g.rng, c["crossover_rate"], c["crossover"]), g.rng, c["mutation_rate"], c["mutation"])
        kid_costs = self._evaluate(kids, state, evaluator)
        # survivors: the fittest of parents and offspring, population size constant
        allpop = np.concatenate([g.population, kids])
        allcost = np.concatenate([g.costs, kid_costs])
        keep = np.argsort(allcost, kind="stable")[: c["population"]]
        g.population, g.costs = allpop[keep], allcost[keep]
        g.generation += 1
