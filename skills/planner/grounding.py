"""Grounding of a skill call's text arguments in the scene graph.

The learned skills were trained on the scenes' own object words ("paper ball", "trash bin"), and
their text encoder sees exactly the argument strings, so a call may only pass names the scene
graph lists at the call's waypoint (or the name of the object already held). Instructions use
other words: an adjective or a place glued to the object ("the red cube in the kitchen"), a
synonym of the listed receptacle ("trash can" for "trash bin"), a category ("the trash" for the
paper ball). `Grounder.resolve` maps a word to one listed name, trying in order:

  exact       the word is listed as written;
  normalised  equal after lower-casing, dropping articles, possessives, a trailing place phrase
              ("in the kitchen") and plurals;
  partial     one name's words contain the other's with the same head noun ("cube" / "red cube",
              "kitchen bin" / "bin"), most shared words first;
  synonym     both fall in one group of `SYNONYMS` ("trash can", "trash bin");
  category    the word is a category of `CATEGORIES` and the name one of its members
              ("trash" -> "paper ball");
  embedding   cosine similarity of sentence embeddings (the offline planner's MiniLM), at least
              `threshold` and `margin` above the runner-up.

Colour words and known kinds guard every inexact rule: "blue cube" never grounds to "red cube",
and "trash can" never to "soda can" (a bin is not trash), however close their embeddings are.
A word no rule grounds is `UnlistedArgument` (the planner replans elsewhere); a word several names
fit equally is `AmbiguousArgument` (replanning cannot fix it; the user must say which).

Replanning after a failure at a waypoint (`Grounder.alternatives`): the other waypoints that list
the word, nearest first. Where none does (one waypoint lists the soda can, and the robot failed to
reach it), excluding that waypoint leaves nothing to ground the call in, so instead of a search
error over every waypoint the grounding says so and names the nearest other waypoints, with the
containers (bins, shelves, tables) they list, as the places to approach from or look in next.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Sequence

import numpy as np

from skills.planner.graph_nodes import Waypoint
from skills.planner.plan import PlanError

# Names of one thing; the first entry names the group in traces. Phrases are normalised.
SYNONYMS: tuple[tuple[str, ...], ...] = (
    ("trash bin", "bin", "trash can", "garbage bin", "garbage can", "waste bin", "wastebasket",
     "waste basket", "rubbish bin", "dustbin", "litter bin"),
    ("recycling bin", "recycle bin", "recycling can", "recycling"),
    ("shelf", "bookshelf", "bookcase", "shelving", "shelf unit"),
    ("door", "closet door", "cabinet door"),
    ("door button", "button", "push button", "push plate", "door opener", "opener button",
     "wheelchair button", "wheelchair push plate"),
    ("table", "kitchen table", "dining table"),
    ("paper ball", "crumpled paper", "paper wad", "ball of paper"),
    ("sofa", "couch"),
)  # fmt: skip
# A category word and the names it covers (the trash and toy pools of the sim scenes).
CATEGORIES: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = (
    (("trash", "garbage", "rubbish", "litter", "waste", "junk"),
     ("paper ball", "soda can", "wrapper", "plastic cup", "tissue box", "bottle cap", "juice box",
      "paper cup", "crumpled paper", "trash")),
    (("toy",), ("toy ball", "toy block", "toy car", "toy rocket", "plush toy", "toy")),
)  # fmt: skip
# Synonym groups (by their first name) of things that hold objects: where a missing object may be.
CONTAINERS = ("trash bin", "recycling bin", "shelf", "table")
COLOURS = frozenset(
    "red green blue yellow pink brown cyan purple orange white black grey gray".split()
)
_DROP = frozenset("the a an some my your this that these those its their our".split())
_PLACE = re.compile(r"\s+(?:in|on|at|from|inside|near|by|under|off|next\s+to)\s+\S.*$")

Embed = Callable[[Sequence[str]], np.ndarray]


class UnlistedArgument(PlanError):
    """No listed name fits the word: the waypoint is wrong (or the object is nowhere)."""

    def __init__(self, word: str, names: Sequence[str], where: str, why: str = ""):
        self.word, self.names, self.where = word, tuple(names), where
        listed = ", ".join(repr(n) for n in names) or "nothing"
        tail = f" ({why})" if why else ""
        super().__init__([f"{word!r} is not listed at {where}, which lists {listed}{tail}"])


class AmbiguousArgument(PlanError):
    """Several listed names fit the word equally well."""

    def __init__(self, word: str, fits: Sequence[str], where: str, rule: str):
        self.word, self.fits, self.where = word, tuple(fits), where
        options = " or ".join(repr(n) for n in fits)
        super().__init__([f"{word!r} at {where} could be {options} ({rule}); say which"])


@dataclasses.dataclass(frozen=True)
class Place:
    """A waypoint offered instead of a failed one.

    Attributes:
      waypoint: its id.
      distance: straight-line distance [m] from the failed waypoint.
      names: what it lists that fits the word, or (for a nearby place) its containers.
    """

    waypoint: str
    distance: float
    names: tuple[str, ...]

    def __str__(self) -> str:
        listed = f": {', '.join(self.names)}" if self.names else ""
        return f"{self.waypoint} ({self.distance:.1f} m{listed})"


@dataclasses.dataclass(frozen=True)
class Alternatives:
    """Where a word could be grounded once the waypoints in `excluded` have failed.

    Attributes:
      word: the argument.
      excluded: waypoint ids given up (failed there before).
      listed_at: every waypoint that lists a fit of the word, excluded or not.
      others: the waypoints not excluded that list a fit, nearest first (a replan goes there).
      nearby: when `others` is empty, the nearest other waypoints (with any containers).
      containers: when `others` is empty, the nearest waypoints that list a container.
      why: one line on why `others` is empty ("" when it is not).
    """

    word: str
    excluded: tuple[str, ...]
    listed_at: tuple[str, ...]
    others: tuple[Place, ...]
    nearby: tuple[Place, ...] = ()
    containers: tuple[Place, ...] = ()
    why: str = ""

    def message(self) -> str:
        if self.others:
            return f"{self.word!r} is also listed at {', '.join(map(str, self.others))}"
        near = ", ".join(map(str, self.nearby)) or "none (no other waypoint)"
        bins = ", ".join(map(str, self.containers)) or "none listed"
        return f"{self.why}; nearest other waypoints: {near}; nearest containers: {bins}"


class NoAlternative(PlanError):
    """Replanning cannot ground the word: every waypoint listing it has failed (or none lists it)."""

    def __init__(self, alternatives: Alternatives, context: Sequence[str] = ()):
        self.alternatives = alternatives
        super().__init__([alternatives.message(), *(c for c in context if c)])


@dataclasses.dataclass(frozen=True)
class Grounding:
    """One resolved word: what was asked, the listed name it became, and by which rule."""

    word: str
    name: str
    rule: str
    score: float = 1.0

    def __str__(self) -> str:
        if self.rule == "exact":
            return f"{self.word!r} (listed)"
        score = f" {self.score:.2f}" if self.rule == "embedding" else ""
        return f"{self.word!r} -> {self.name!r} ({self.rule}{score})"


@dataclasses.dataclass(frozen=True)
class GroundingConfig:
    """Thresholds and tables of the resolver.

    Attributes:
      threshold: cosine similarity an embedding match must reach: above what MiniLM gives
        unrelated furniture ("sofa"/"shelf"), below what it gives a name and its short form
        ("soda"/"soda can").
      margin: how far the best embedding match must lead the runner-up.
      synonyms: groups of names of one thing.
      categories: (category words, member names) pairs.
    """

    threshold: float = 0.6
    margin: float = 0.05
    synonyms: tuple[tuple[str, ...], ...] = SYNONYMS
    categories: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = CATEGORIES

    def __post_init__(self):
        if not 0.0 < self.threshold <= 1.0 or self.margin < 0.0:
            raise ValueError(
                f"GroundingConfig: threshold must be in (0, 1] and margin >= 0, got "
                f"{self.threshold}, {self.margin}"
            )


def singular(word: str) -> str:
    """A crude singular ("boxes" -> "box", "shelves" -> "shelf"); both sides get the same."""
    if len(word) <= 3:
        return word
    if word.endswith("ies"):
        return word[:-3] + "y"
    if word.endswith("lves"):
        return word[:-3] + "f"
    if word.endswith(("ches", "shes", "sses", "xes")):
        return word[:-2]
    if word.endswith("s") and not word.endswith(("ss", "us", "is")):
        return word[:-1]
    return word


def normalise(text: str, *, strip_place: bool = False) -> str:
    """Lower case, no articles / possessives / punctuation, singular words."""
    s = text.lower().strip()
    if strip_place:
        s = _PLACE.sub("", s) or s
    s = re.sub(r"['\u2019]s\b", "", s)
    words = re.sub(r"[^a-z0-9]+", " ", s).split()
    return " ".join(singular(w) for w in words if w not in _DROP)


def _normalised(phrases: Sequence[str]) -> tuple[str, ...]:
    return tuple(normalise(p) for p in phrases)


def _ends_with(words: list[str], phrase: str) -> bool:
    p = phrase.split()
    return len(p) <= len(words) and words[-len(p) :] == p


class Grounder:
    """Resolves skill-call words to listed names (rules in the module docstring)."""

    def __init__(self, cfg: GroundingConfig | None = None, embed: Embed | None = None):
        """`embed`: texts -> (N, D) unit vectors; None leaves out the embedding rule."""
        self.cfg = cfg if cfg is not None else GroundingConfig()
        self.embed = embed
        self._groups = tuple(_normalised(g) for g in self.cfg.synonyms)
        self._cats = tuple(
            (_normalised(words), _normalised(members)) for words, members in self.cfg.categories
        )

    def group(self, norm: str) -> str | None:
        """The synonym group of a normalised name (its longest matching suffix), or None."""
        words = norm.split()
        best: tuple[int, str] | None = None
        for g in self._groups:
            for p in g:
                if _ends_with(words, p) and (best is None or len(p.split()) > best[0]):
                    best = (len(p.split()), g[0])
        return None if best is None else best[1]

    def categories(self, norm: str) -> frozenset[str]:
        """Categories a normalised name names (its head word) or belongs to (a member suffix)."""
        words = norm.split()
        return frozenset(
            cat_words[0]
            for cat_words, members in self._cats
            if words and (words[-1] in cat_words or any(_ends_with(words, m) for m in members))
        )

    def _kinds(self, norm: str) -> frozenset[str]:
        g = self.group(norm)
        return self.categories(norm) | ({g} if g is not None else set())

    def _compatible(self, w: str, c: str) -> bool:
        """No contradicting colour and no disjoint known kinds."""
        cw, cc = COLOURS.intersection(w.split()), COLOURS.intersection(c.split())
        if cw and cc and not cw & cc:
            return False
        kw, kc = self._kinds(w), self._kinds(c)
        return not kw or not kc or bool(kw & kc)

    def resolve(self, word: str, names: Sequence[str], where: str = "the waypoint") -> Grounding:
        """The listed name `word` means.

        Args:
          word: the decomposition's argument.
          names: the names listed where the call happens.
          where: for messages (a waypoint id).

        Raises:
          UnlistedArgument: no rule grounds `word` in `names`.
          AmbiguousArgument: a rule fits several names equally.
        """
        names = tuple(dict.fromkeys(names))
        if word in names:
            return Grounding(word, word, "exact")
        w = normalise(word, strip_place=True)
        norms = {n: normalise(n) for n in names}
        ok = [n for n in names if self._compatible(w, norms[n])]
        equal = [n for n in ok if norms[n] == w]
        if equal:
            return self._one(word, equal, where, "normalised")
        ws = set(w.split())
        partial = [
            (len(ws & set(norms[n].split())), n)
            for n in ok
            if norms[n].split()[-1:] == w.split()[-1:]
            and (ws <= set(norms[n].split()) or set(norms[n].split()) <= ws)
        ]
        if partial:
            top = max(k for k, _ in partial)
            return self._one(word, [n for k, n in partial if k == top], where, "partial")
        group = self.group(w)
        if group is not None:
            same = [n for n in ok if self.group(norms[n]) == group]
            if same:
                return self._one(word, same, where, "synonym")
        cats = self.categories(w)
        if cats:
            members = [n for n in ok if self.categories(norms[n]) & cats]
            if members:
                return self._one(word, members, where, "category")
        return self._by_embedding(word, w, ok, norms, names, where)

    def fits(self, word: str, names: Sequence[str]) -> bool:
        """Whether some listed name grounds `word` (an ambiguous fit counts: it is there)."""
        try:
            self.resolve(word, names)
        except UnlistedArgument:
            return False
        except AmbiguousArgument:
            return True
        return True

    def alternatives(
        self,
        word: str,
        waypoints: Sequence[Waypoint],
        excluded: Sequence[str],
        origin: str | None = None,
        k: int = 3,
    ) -> Alternatives:
        """Where `word` can still be grounded after the waypoints `excluded` failed.

        Args:
          waypoints: the scene graph's waypoints.
          excluded: ids given up (the failed waypoint among them).
          origin: the waypoint distances are measured from (default: the first excluded one
            that lists the word, else the first excluded one).
          k: how many nearby waypoints to offer when no other waypoint lists the word.
        """
        by_id = {w.id: w for w in waypoints}
        unknown = [e for e in (*excluded, origin) if e is not None and e not in by_id]
        if unknown:
            raise ValueError(f"alternatives: {unknown} are not waypoints of the graph")
        gone = tuple(dict.fromkeys(excluded))
        listed = tuple(w.id for w in waypoints if self.fits(word, w.objects))
        ref_id = origin or next((w for w in gone if w in listed), gone[0] if gone else None)
        ref = by_id[ref_id].pose if ref_id is not None else None

        def place(w: Waypoint, names: tuple[str, ...]) -> Place:
            return Place(w.id, 0.0 if ref is None else float(w.pose.distance(ref)), names)

        others = sorted(
            (place(by_id[i], self._fitting(word, by_id[i].objects)) for i in listed
             if i not in gone),
            key=lambda p: p.distance,
        )  # fmt: skip
        if others:
            return Alternatives(word, gone, listed, tuple(others))
        if listed:
            failed = ", ".join(listed)
            why = f"{word!r} is listed only at {failed}, given up after failing there"
        else:
            why = f"{word!r} is listed at no waypoint"
        rest = [w for w in waypoints if w.id not in gone and w.id != ref_id]
        nearby = sorted((place(w, self.containers(w.objects)) for w in rest),
                        key=lambda p: p.distance)  # fmt: skip
        holders = tuple(p for p in nearby if p.names)[:k]
        return Alternatives(word, gone, listed, (), tuple(nearby[:k]), holders, why)

    def containers(self, names: Sequence[str]) -> tuple[str, ...]:
        """The names among `names` that are containers (`CONTAINERS` synonym groups)."""
        return tuple(n for n in names if self.group(normalise(n)) in CONTAINERS)

    def _fitting(self, word: str, names: Sequence[str]) -> tuple[str, ...]:
        """The listed names `word` grounds to (several when ambiguous)."""
        try:
            return (self.resolve(word, names).name,)
        except AmbiguousArgument as e:
            return e.fits
        except UnlistedArgument:
            return ()

    def _one(self, word: str, fits: list[str], where: str, rule: str) -> Grounding:
        if len(fits) > 1:
            raise AmbiguousArgument(word, fits, where, rule)
        return Grounding(word, fits[0], rule)

    def _by_embedding(
        self,
        word: str,
        w: str,
        ok: list[str],
        norms: dict[str, str],
        names: tuple[str, ...],
        where: str,
    ) -> Grounding:
        if not names:
            raise UnlistedArgument(word, names, where)
        if not ok:
            raise UnlistedArgument(word, names, where, "every name differs in colour or kind")
        if self.embed is None:
            raise UnlistedArgument(word, names, where, "no embedding model given")
        try:
            e = self.embed([w, *(norms[n] for n in ok)])
        except ImportError as err:
            raise UnlistedArgument(word, names, where, f"embedding unavailable: {err}") from None
        sims = e[1:] @ e[0]
        order = np.argsort(-sims)
        best = float(sims[order[0]])
        second = float(sims[order[1]]) if len(ok) > 1 else -1.0
        if best < self.cfg.threshold:
            why = f"closest {ok[order[0]]!r} at similarity {best:.3f} < {self.cfg.threshold}"
            raise UnlistedArgument(word, names, where, why)
        if best - second < self.cfg.margin:
            raise AmbiguousArgument(
                word, [ok[order[0]], ok[order[1]]], where, f"embedding {best:.3f} vs {second:.3f}"
            )
        return Grounding(word, ok[order[0]], "embedding", best)
