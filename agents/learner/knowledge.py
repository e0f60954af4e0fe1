"""The learner's knowledge base and its persistence (one JSON file).

Holds the Q-table and visit counts, the dynamic model, the arbitrator's records, the last GA
formation that paid off in each state (the GA's seed), where the robots stand now (the last
round's contacts), the wall margin learned from the leader's rejections, the push lengths'
rewards per context (pushlength.py), metadata (format
version, table shape, rounds learned) and the ids (``term/round``)
of every experience of the current episode taken in, learned from or not: a restarted learner
takes each missed experience in exactly once, and ``boxpush check`` proves from the log that none
was lost. Files written before the newer fields existed still load (they start empty). The
object is immutable: learning returns a new one, so a half-applied update can never be saved.

``load`` treats a missing file as "start fresh" and **everything else that is wrong as an error**
(:class:`KnowledgeError`, naming the file and the problem): a corrupt or truncated file, a wrong
version, a table whose shape differs from the parameters. Silently starting over would throw
away what the team learned. ``save`` is atomic: a temporary file in the same directory, flushed
and fsynced, then ``os.replace`` (and the directory fsynced), so a crash leaves the old file or
the new one, never half of either.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.learner.arbitrator import ArbiterStats
from agents.learner.dynamics import DynamicModel
from agents.learner.params import LearnerParams, to_jsonable
from agents.learner.pushlength import PushLengthStats

__all__ = ["DIR_FSYNC_FAILURES", "FORMAT_VERSION", "KnowledgeBase", "KnowledgeError",
           "experience_id", "load", "save", "to_text", "write_atomic"]

log = logging.getLogger(__name__)

#: Directory fsyncs refused so far, per directory (see ``_fsync_dir``).
DIR_FSYNC_FAILURES: Counter[str] = Counter()

#: Bump when the file layout changes; older files are then refused by name, not misread.
#: 2: the arbitrator's records hold residuals (realised - estimate), not rewards.
FORMAT_VERSION = 2


def experience_id(term: int, round: int) -> str:
    """An experience's id: one leader per term and one experience per round make it unique."""
    return f"{term}/{round}"


class KnowledgeError(ValueError):
    """A knowledge-base file exists but cannot be used; the message names the file and why."""


@dataclass(frozen=True, eq=False)
class KnowledgeBase:
    """What the learner knows. Arrays are read-only; :func:`decide.learn` returns a new base."""

    q: NDArray[np.float64]  #: (n_bins, n_actions) Q values
    visits: NDArray[np.int64]  #: (n_bins, n_actions) updates applied to each entry
    dynamics: DynamicModel
    arbiter: ArbiterStats
    rounds: int = 0  #: experiences learned from
    version: int = FORMAT_VERSION
    #: Ids of the experiences taken in, in order (see :func:`experience_id`), in ``episode``.
    experiences: tuple[str, ...] = ()
    episode: str = ""
    #: state bin -> genes of the last GA strategy that gained ground there (a seed for the GA)
    elites: Mapping[int, tuple[int, ...]] = field(default_factory=dict)
    #: extra standing margin learned from the leader's rejections (reach.py)
    wall_margin: float = 0.0
    episodes: int = 0  #: episodes that used this base (the training curve counts them)
    #: where the robots stand now: the contacts (β) of the last round taken in, this episode
    #: (a walk to new ones costs a round time: formation.py)
    formation: tuple[float, ...] = ()
    #: per context and push length, rounds advised and their reward per second of round;
    #: None: nothing learned yet (a file written before it existed, too)
    push_lengths: PushLengthStats | None = None

    def __post_init__(self) -> None:
        if self.q.ndim != 2 or self.q.shape != self.visits.shape:
            raise ValueError(f"q {self.q.shape} and visits {self.visits.shape} must be equal 2-D")
        self.q.setflags(write=False)
        self.visits.setflags(write=False)

    @classmethod
    def fresh(cls, params: LearnerParams | None = None) -> KnowledgeBase:
        """An empty base: Q = 0 (as §IV.A says), no visits, the dynamic model's prior."""
        p = params or LearnerParams()
        shape = (p.q.n_bins, p.q.n_actions)
        return cls(np.zeros(shape), np.zeros(shape, dtype=np.int64),
                   DynamicModel.prior(p.dynamics), ArbiterStats(),
                   push_lengths=PushLengthStats.fresh(p.push))

    @property
    def shape(self) -> tuple[int, int]:
        """(n_bins, n_actions)."""
        return self.q.shape[0], self.q.shape[1]

    def check(self, params: LearnerParams, source: str = "knowledge base") -> None:
        """Raise :class:`KnowledgeError` unless the table shape matches ``params``."""
        want = (params.q.n_bins, params.q.n_actions)
        if self.shape != want:
            raise KnowledgeError(f"{source}: Q-table is {self.shape[0]} bins x {self.shape[1]} "
                                 f"actions but the parameters want {want[0]} x {want[1]}")
        pl = self.push_lengths
        arms = (params.push.contexts, len(params.push.arms))
        if pl is not None and pl.shape != arms:
            raise KnowledgeError(f"{source}: push lengths are {pl.shape[0]} contexts x "
                                 f"{pl.shape[1]} arms but the parameters want "
                                 f"{arms[0]} x {arms[1]}")

    def push_stats(self, params: LearnerParams) -> PushLengthStats:
        """The push lengths' records (fresh ones when none were kept)."""
        return self.push_lengths or PushLengthStats.fresh(params.push)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (the file's content)."""
        return {"version": self.version, "n_bins": self.shape[0], "n_actions": self.shape[1],
                "rounds": self.rounds, "q": self.q.tolist(), "visits": self.visits.tolist(),
                "dynamics": to_jsonable(self.dynamics), "arbiter": to_jsonable(self.arbiter),
                "elites": {str(k): list(v) for k, v in sorted(self.elites.items())},
                "wall_margin": self.wall_margin, "episodes": self.episodes,
                "episode": self.episode, "experiences": list(self.experiences),
                "formation": list(self.formation),
                "push_lengths": None if self.push_lengths is None
                else self.push_lengths.to_dict()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "knowledge base") -> KnowledgeBase:
        """Validate and build; any problem is a :class:`KnowledgeError` naming ``source``."""
        if data.get("version") != FORMAT_VERSION:
            raise KnowledgeError(f"{source}: format version {data.get('version')!r}, "
                                 f"this learner reads version {FORMAT_VERSION}")
        try:
            q = np.array(data["q"], dtype=np.float64)
            visits = np.array(data["visits"], dtype=np.int64)
            shape = (int(data["n_bins"]), int(data["n_actions"]))
            if q.shape != shape or visits.shape != shape:
                raise ValueError(f"q {q.shape} / visits {visits.shape}, header says {shape}")
            if not np.isfinite(q).all() or (visits < 0).any():
                raise ValueError("non-finite Q value or negative visit count")
            taken = data.get("experiences", [])  # absent in files written before it existed
            if not (isinstance(taken, list) and all(isinstance(i, str) for i in taken)):
                raise ValueError("experiences must be a list of ids")
            elites = {int(k): tuple(int(g) for g in v)
                      for k, v in dict(data.get("elites", {})).items()}
            if any(not 0 <= k < shape[0] or not all(0 <= g < 1024 for g in v)
                   for k, v in elites.items()):
                raise ValueError("an elite's state bin or gene is out of range")
            margin = float(data.get("wall_margin", 0.0))
            if not 0.0 <= margin < float("inf"):
                raise ValueError("wall_margin must be finite and >= 0")
            formation = tuple(float(b) for b in data.get("formation", ()))
            if not all(0.0 <= b < 1.0 for b in formation):
                raise ValueError("a formation's contacts must be in [0, 1)")
            raw_lengths = data.get("push_lengths")
            push_lengths = None if raw_lengths is None else PushLengthStats.from_dict(
                raw_lengths)
            kb = cls(q, visits, DynamicModel.from_dict(data["dynamics"]),
                     ArbiterStats.from_dict(data["arbiter"]), int(data["rounds"]),
                     elites=elites, wall_margin=margin, episodes=int(data.get("episodes", 0)),
                     experiences=tuple(taken), episode=str(data.get("episode", "")),
                     formation=formation, push_lengths=push_lengths)
        except (KeyError, TypeError, ValueError) as exc:
            what = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
            raise KnowledgeError(f"{source}: malformed knowledge base: {what}") from exc
        return kb


def load(path: str | os.PathLike[str], params: LearnerParams | None = None) -> KnowledgeBase:
    """Read a knowledge base; a missing file gives a fresh one, any other problem raises."""
    p = Path(path)
    if not p.exists():
        return KnowledgeBase.fresh(params)
    try:
        data = json.loads(p.read_text(encoding="utf-8"),
                          parse_constant=_refuse_constant)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise KnowledgeError(f"{p}: cannot read knowledge base: {exc}") from exc
    if not isinstance(data, dict):
        raise KnowledgeError(f"{p}: expected a JSON object, found {type(data).__name__}")
    kb = KnowledgeBase.from_dict(data, source=str(p))
    if params is not None:
        kb.check(params, source=str(p))
    return kb


def save(kb: KnowledgeBase, path: str | os.PathLike[str]) -> None:
    """Write atomically: temp file in the same directory, fsync, ``os.replace``, fsync the dir."""
    write_atomic(to_text(kb), path)  # dumps fails before disk


def to_text(kb: KnowledgeBase) -> str:
    """The file's text for ``kb`` (strict JSON: a non-finite number is an error here)."""
    return json.dumps(kb.to_dict(), allow_nan=False)


def write_atomic(text: str, path: str | os.PathLike[str], durable: bool = True) -> None:
    """Replace ``path`` by ``text`` so that a crash leaves the old file or the new, whole.

    ``durable=False`` leaves out the two fsyncs: the file is still whole whenever the process
    dies (the kernel keeps what was written), but a crash of the machine may lose the write.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            if durable:
                os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if durable:
        _fsync_dir(p.parent)


def _fsync_dir(directory: Path) -> None:
    """Make the rename itself durable (POSIX). Some filesystems refuse a directory fsync: then
    the save stands (the file is complete either way), and the refusal is counted in
    :data:`DIR_FSYNC_FAILURES` and logged the first time for that directory."""
    try:
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        DIR_FSYNC_FAILURES[str(directory)] += 1
        if DIR_FSYNC_FAILURES[str(directory)] == 1:
            log.warning("cannot fsync directory %s (a crash may undo the last save's rename; "
                        "further failures only counted): %s", directory, exc)


def _refuse_constant(name: str) -> float:
    """JSON's NaN/Infinity extensions are not valid knowledge: refuse them while parsing."""
    raise ValueError(f"non-finite number {name} in JSON")

