"""The offline planner: a rule-grammar decomposer and an embedding-similarity node scorer.

No network: `RuleDecomposer` decomposes instructions with a small grammar (below), deterministic
by construction, and `EmbeddingScorer` scores scene-graph nodes by the cosine similarity between
the task's place query and each node's text (name, description, objects) under all-MiniLM-L6-v2
(`embedding.MiniLMEncoder`). Together they stand in for the LLM of WildLMa-Planner when none is
reachable; `planner.offline_planner()` wires them up.

Grammar (lower-cased; clauses split on "then", ";", ". " and on ", "/"and" before a verb; a title
before ":" is dropped; "the/a/an" are stripped from noun phrases; "it"/"them" name what is held):

  go|walk|navigate|head to <place>                        -> navigate
  clean|collect|tidy|throw away <objs> [in|on|from <place>] -> per object: navigate, pick,
                                                             navigate, place in the trash bin
  pick up|grab|get|fetch <objs> [from|in|on|at <place>]   -> per object: navigate, pick
  move|put|place|bring|take|drop|throw <objs> [from <place>] to|onto|into|on|in <receptacle>
                                                          -> per object: [navigate, pick,]
                                                             navigate, place
  open <object> [in|of <place>]                           -> navigate, open_door
  press|push <object> [in|at|on|by <place>]               -> navigate, press_button

A clean/pick clause followed by "drop|put it in <receptacle>" places in that receptacle instead.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence

import numpy as np

from skills.planner.coarse import Decomposition, check_tasks
from skills.planner.embedding import MiniLMEncoder, load_encoder
from skills.planner.plan import PlanError, Task
from skills.planner.scene_graph import NodeView
from skills.registry import SkillRegistry

_VERBS = (
    "go|walk|navigate|head|come|move|put|place|bring|take|carry|return|deliver|transfer|drop|"
    "throw|toss|dump|pick|grab|grasp|get|fetch|lift|open|press|push|hit|clean|collect|tidy|"
    "dispose"
)
_SPLIT = re.compile(
    rf"\s*(?:;|\.\s+|,?\s+and\s+then\s+|,?\s+then\s+|,\s*(?:and\s+)?(?=(?:{_VERBS})\b)"
    rf"|\s+and\s+(?=(?:{_VERBS})\b))\s*"
)
_PRONOUN = {"it", "them", "this", "that", "these", "those"}
_ARTICLE = re.compile(r"^(?:the|a|an|some|all|all\s+the|my|your|this|that|these|those)\s+")
_LOC = re.compile(r"^(?P<obj>.+?)\s+(?:in|on|at|from)\s+(?P<loc>.+)$")
_LIST = re.compile(r"\s*,\s*(?:and\s+)?|\s+and\s+")

_NAV = re.compile(
    r"^(?:go|walk|navigate|head|come|move)\s+(?:back\s+)?(?:to|into|towards?)\s+(?P<loc>.+)$"
)
_CLEAN = re.compile(
    r"^(?:clean(?:\s+up)?|collect|tidy(?:\s+up)?|throw\s+away|throw\s+out|dispose\s+of|"
    r"get\s+rid\s+of)\s+(?P<objs>.+?)(?:\s+(?:in|on|from|at|around|off)\s+(?P<loc>.+))?$"
)
_MOVE_VERBS = r"(?:move|put|place|bring|take|carry|return|deliver|transfer|drop|throw|toss|dump)"
_MOVE_STRONG = re.compile(
    rf"^{_MOVE_VERBS}\s+(?P<objs>.+?)(?:\s+(?:from|off(?:\s+of)?)\s+(?P<src>.+?))?"
    r"\s+(?:to|onto|into|back\s+to|back\s+on(?:to)?|inside)\s+(?P<dest>.+)$"
)
_MOVE_WEAK = re.compile(
    rf"^{_MOVE_VERBS}\s+(?P<objs>.+?)(?:\s+(?:from|off(?:\s+of)?)\s+(?P<src>.+?))?"
    r"\s+(?:on|in)\s+(?P<dest>.+)$"
)
_FETCH = re.compile(
    r"^(?:pick\s+up|pick|grab|grasp|get|fetch|lift)\s+(?P<objs>.+?)"
    r"(?:\s+(?:from|in|on|at|off)\s+(?P<loc>.+))?$"
)
_OPEN = re.compile(r"^open\s+(?P<obj>.+?)(?:\s+(?:in|of|at|to)\s+(?P<loc>.+))?$")
_PRESS = re.compile(
    r"^(?:press|push|hit)\s+(?P<obj>.+?)(?:\s+(?:in|at|on|by|next\s+to)\s+(?P<loc>.+))?$"
)

GRAMMAR_HELP = (
    "the offline rule grammar understands: 'go to <place>'; 'pick up <objects> [in <place>]'; "
    "'put/move <objects> [from <place>] to/on/in <receptacle>'; 'clean/collect <objects> "
    "[in <place>] [and drop it in <receptacle>]'; 'open <object>'; 'press <object>'; clauses "
    "joined by 'then' or 'and'. Use an LLM backend for free-form instructions."
)


def _np(s: str | None) -> str:
    """A noun phrase without leading articles and trailing politeness."""
    if s is None:
        return ""
    s = re.sub(r"\s+(?:please|for me|now)$", "", s.strip().strip(",. "))
    prev = None
    while prev != s:
        prev, s = s, _ARTICLE.sub("", s)
    return s.strip()


def _objs(s: str) -> list[str]:
    return [o for o in (_np(x) for x in _LIST.split(s)) if o]


def _at(obj: str, loc: str) -> str:
    return f"{obj} in the {loc}" if loc else obj


_CONTAINERS = (
    "bin",
    "can",
    "box",
    "basket",
    "drawer",
    "bag",
    "bucket",
    "sink",
    "cabinet",
    "fridge",
)


def _into(receptacle: str) -> str:
    """The preposition for putting something there ("in the trash bin", "on the shelf")."""
    return "in" if receptacle.split()[-1] in _CONTAINERS else "on"


@dataclasses.dataclass(frozen=True)
class _Intent:
    kind: str  # goto | fetch | deliver | move | operate
    objs: tuple[str, ...] = ()
    loc: str = ""
    dest: str = ""
    skill: str = ""


@dataclasses.dataclass(frozen=True)
class RuleGrammarConfig:
    """Skill names the grammar emits and its defaults.

    Attributes:
      navigate: the navigation skill.
      pick: the grasping skill (text arg "object").
      place: the placing skill (text args "object", "receptacle").
      open: the door-opening skill (text arg "object").
      press: the button-pressing skill (text arg "object").
      trash_receptacle: where "clean"/"collect" put things when no receptacle is named.
    """

    navigate: str = "navigate"
    pick: str = "pick"
    place: str = "place"
    open: str = "open_door"
    press: str = "press_button"
    trash_receptacle: str = "trash bin"


class RuleDecomposer:
    """Deterministic decomposition by the grammar in the module docstring."""

    def __init__(self, cfg: RuleGrammarConfig | None = None):
        self.cfg = cfg if cfg is not None else RuleGrammarConfig()

    def clauses(self, instruction: str) -> list[str]:
        """The instruction split into normalised clauses."""
        text = re.sub(r"\s+", " ", instruction.strip().lower())
        text = re.sub(r"^(?:please\s+|can you\s+|could you\s+|robot,?\s+)+", "", text)
        if ":" in text:
            head, _, tail = text.partition(":")
            text = tail.strip() or head.strip()
        text = text.rstrip(".!? ")
        parts = [
            re.sub(r"^(?:please|also|and|first|finally|next)\s+", "", p.strip())
            for p in _SPLIT.split(text)
        ]
        return [p for p in parts if p]

    def _intent(self, clause: str) -> _Intent:
        c = self.cfg
        if m := _NAV.match(clause):
            return _Intent("goto", loc=_np(m["loc"]))
        if m := _CLEAN.match(clause):
            return _Intent(
                "move", _objs_checked(m["objs"], clause), _np(m["loc"]), c.trash_receptacle
            )
        for rx in (_MOVE_STRONG, _MOVE_WEAK):
            if m := rx.match(clause):
                objs = tuple(_objs(m["objs"]))
                if len(objs) == 1 and objs[0] in _PRONOUN:
                    return _Intent("deliver", (), dest=_np(m["dest"]))
                objs, src = _objs_checked(m["objs"], clause), _np(m["src"])
                loc = _LOC.match(objs[-1])
                if not src and loc is not None:  # "throw the trash in the hallway into the bin"
                    objs, src = (*objs[:-1], loc["obj"]), _np(loc["loc"])
                return _Intent("move", objs, src, _np(m["dest"]))
        if m := _FETCH.match(clause):
            return _Intent("fetch", _objs_checked(m["objs"], clause), _np(m["loc"]))
        if m := _OPEN.match(clause):
            return _Intent("operate", (_np(m["obj"]),), _np(m["loc"]), skill=c.open)
        if m := _PRESS.match(clause):
            return _Intent("operate", (_np(m["obj"]),), _np(m["loc"]), skill=c.press)
        raise PlanError([f"cannot parse {clause!r}: {GRAMMAR_HELP}"])

    def decompose(self, instruction: str, registry: SkillRegistry) -> Decomposition:
        """Tasks for `instruction`; PlanError if a clause is outside the grammar."""
        c = self.cfg
        clauses = self.clauses(instruction)
        if not clauses:
            raise PlanError([f"empty instruction {instruction!r}"])
        intents = [self._intent(cl) for cl in clauses]
        # "clean X ... and drop it in Y" / "pick up X and put it on Y": one move into Y.
        merged: list[_Intent] = []
        for it in intents:
            prev = merged[-1] if merged else None
            if it.kind == "deliver" and prev is not None and prev.kind in ("fetch", "move"):
                merged[-1] = _Intent("move", prev.objs, prev.loc, it.dest)
            else:
                merged.append(it)
        tasks: list[Task] = []
        held: str | None = None
        notes: list[str] = []

        def nav(query: str, what: str) -> None:
            tasks.append(Task(c.navigate, {}, query, f"navigate to the {what}"))

        def pick(obj: str, loc: str) -> None:
            q = _at(obj, loc)
            nav(q, q)
            tasks.append(Task(c.pick, {"object": obj}, q, f"pick up the {obj}"))

        def place(obj: str, dest: str) -> None:
            nav(dest, dest)
            args = {"object": obj, "receptacle": dest}
            tasks.append(Task(c.place, args, dest, f"place the {obj} {_into(dest)} the {dest}"))

        for it in merged:
            if it.kind == "goto":
                nav(it.loc, it.loc)
                notes.append(f"go to the {it.loc}")
            elif it.kind == "fetch":
                for o in it.objs:
                    pick(o, it.loc)
                    held = o
                notes.append(f"pick up {', '.join(it.objs)}")
            elif it.kind == "deliver":
                if held is None:
                    why = "'it' refers to no object picked up earlier"
                    raise PlanError([f"{instruction!r}: {why}; {GRAMMAR_HELP}"])
                place(held, it.dest)
                notes.append(f"put the {held} in the {it.dest}")
                held = None
            elif it.kind == "move":
                for o in it.objs:
                    if held != o:
                        pick(o, it.loc)
                    place(o, it.dest)
                    held = None
                src = f" from the {it.loc}" if it.loc else ""
                notes.append(f"bring {', '.join(it.objs)}{src} to the {it.dest}, one at a time")
            elif it.kind == "operate":
                o = it.objs[0]
                q = _at(o, it.loc)
                nav(q, q)
                tasks.append(Task(it.skill, {"object": o}, q, f"{it.skill.replace('_', ' ')} {o}"))
                notes.append(f"{it.skill} the {o}")
        check_tasks(tasks, registry)
        reasoning = f"rule grammar: clauses {clauses} -> " + "; ".join(notes)
        return Decomposition(tuple(tasks), reasoning)


def _objs_checked(s: str, clause: str) -> tuple[str, ...]:
    objs = tuple(_objs(s))
    if not objs or any(o in _PRONOUN for o in objs):
        raise PlanError([f"cannot tell which object {clause!r} means: {GRAMMAR_HELP}"])
    return objs


class EmbeddingScorer:
    """Node score = cosine similarity of the query and the node text under all-MiniLM-L6-v2."""

    def __init__(self, encoder: MiniLMEncoder | None = None):
        self.encoder = encoder if encoder is not None else load_encoder()
        self._cache: dict[str, np.ndarray] = {}

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        """(N, D) unit embeddings, cached per text."""
        new = [t for t in dict.fromkeys(texts) if t not in self._cache]
        if new:
            for t, e in zip(new, self.encoder.encode(new), strict=True):
                self._cache[t] = e
        return np.stack([self._cache[t] for t in texts])

    def score(self, task: str, query: str, candidates: Sequence[NodeView]) -> list[float]:
        if not query:
            raise ValueError("EmbeddingScorer needs a non-empty place query")
        e = self.embed([query, *(c.text() for c in candidates)])
        return [float(x) for x in e[1:] @ e[0]]
