"""Grounding of text arguments: the resolver's rules, and the planner on a graph of one's own,
through the offline planner and the LLM path, with the error path (replan, then PlanError)."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from skills.interface import SymbolicState
from skills.planner.builder import SceneDescription, SceneRoom, SceneWaypoint, export_scenes
from skills.planner.coarse import LLMDecomposer
from skills.planner.fine import FunctionScorer
from skills.planner.grounding import (
    AmbiguousArgument,
    Grounder,
    GroundingConfig,
    NoAlternative,
    UnlistedArgument,
    normalise,
)
from skills.planner.plan import Plan, PlanError, SkillCall, Task, check_plan
from skills.planner.planner import Planner
from skills.planner.scene_graph import SceneGraph
from skills.registry import default_registry

REG = default_registry()


def flat() -> SceneGraph:
    """A user's own flat: a hallway with a red cube and a paper ball, a kitchen with two bins,
    a study with a shelf and a blue book."""
    wp = SceneWaypoint
    d = SceneDescription(
        name="flat",
        building="my_flat",
        rooms=(
            SceneRoom(
                "hallway",
                (wp("door", 0, 0), wp("rug", 3, 0, 0, "a rug", ("red cube", "paper ball"))),
            ),
            SceneRoom(
                "kitchen",
                (wp("door", 3, 2), wp("corner", 4, 4, 0, "the bins", ("bin", "recycling bin"))),
            ),
            SceneRoom(
                "study",
                (wp("door", 0, 2), wp("shelf", -1, 4, 0, "a bookshelf", ("shelf", "blue book"))),
            ),
        ),
        connections=(("hallway/rug", "kitchen/door"), ("hallway/door", "study/door")),
    )
    return SceneGraph.from_dict(export_scenes([d]))


# ---- the resolver ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "word, names, name, rule",
    [
        ("red cube", ("red cube", "paper ball"), "red cube", "exact"),
        ("the Red Cubes", ("red cube",), "red cube", "normalised"),
        ("the red cube in the kitchen", ("red cube", "blue block"), "red cube", "normalised"),
        ("kitchen's red cube", ("red cube",), "red cube", "partial"),
        ("cube", ("red cube", "paper ball"), "red cube", "partial"),
        ("big red cube", ("red cube", "cube"), "red cube", "partial"),
        ("kitchen bin", ("bin", "recycling bin"), "bin", "partial"),
        ("trash can", ("trash bin", "recycling bin"), "trash bin", "synonym"),
        ("garbage can", ("bin", "recycling bin"), "bin", "synonym"),
        ("bookcase", ("shelf", "blue book"), "shelf", "synonym"),
        ("door opener", ("door button",), "door button", "synonym"),
        ("crumpled paper", ("paper ball", "soda can"), "paper ball", "synonym"),
        ("the trash", ("green wrapper", "red cube"), "green wrapper", "category"),
        ("trash", ("paper ball",), "paper ball", "category"),
    ],
)
def test_resolver_rules(word, names, name, rule):
    g = Grounder().resolve(word, names, "W")
    assert (g.name, g.rule) == (name, rule)


@pytest.mark.parametrize(
    "word, names, message",
    [
        ("blue cube", ("red cube",), "differs in colour or kind"),
        ("trash can", ("soda can",), "differs in colour or kind"),  # a bin is not trash
        ("trash", ("trash bin",), "differs in colour or kind"),
        ("sofa", ("trash bin", "paper ball"), "'sofa' is not listed at W"),
        ("mug", (), "which lists nothing"),
        ("lamp", ("red cube",), "no embedding model given"),
    ],
)
def test_resolver_rejects(word, names, message):
    with pytest.raises(UnlistedArgument, match=message):
        Grounder().resolve(word, names, "W")


def test_resolver_ambiguity_is_its_own_error():
    with pytest.raises(AmbiguousArgument, match="'cube' at W could be 'red cube' or 'blue cube'"):
        Grounder().resolve("cube", ("red cube", "blue cube"), "W")


def fake_embed(table):
    """Unit vectors from a {text: vector} table (unknown texts get an orthogonal axis)."""

    def embed(texts):
        out = np.zeros((len(texts), 4), np.float32)
        for i, t in enumerate(texts):
            v = np.asarray(table.get(t, (0, 0, 0, 1)), np.float32)
            out[i] = v / np.linalg.norm(v)
        return out

    return embed


def test_embedding_rule_threshold_and_margin():
    embed = fake_embed({"couchy": (1, 0.1, 0, 0), "sofa": (1, 0, 0, 0), "chair": (0, 1, 0, 0)})
    g = Grounder(embed=embed).resolve("couchy", ("sofa", "chair"), "W")
    assert (g.name, g.rule) == ("sofa", "embedding") and g.score > 0.99
    strict = Grounder(GroundingConfig(threshold=0.999), embed=embed)
    with pytest.raises(UnlistedArgument, match="similarity 0.995 < 0.999"):
        strict.resolve("couchy", ("sofa", "chair"), "W")
    close = fake_embed({"seat": (1, 1, 0, 0), "sofa": (1, 0, 0, 0), "chair": (0, 1, 0, 0)})
    with pytest.raises(AmbiguousArgument, match="embedding 0.707 vs 0.707"):
        Grounder(embed=close).resolve("seat", ("sofa", "chair"), "W")


def test_embedding_rule_with_minilm():
    from skills.planner.embedding import encode

    g = Grounder(embed=encode)
    assert g.resolve("soda", ("soda can", "trash bin"), "W").name == "soda can"
    with pytest.raises(UnlistedArgument, match="closest 'red cube' at similarity 0.30"):
        g.resolve("lamp", ("red cube", "blue book"), "W")


def test_normalise():
    assert normalise("The kitchen's Boxes!") == "kitchen box"
    assert normalise("shelves in the study", strip_place=True) == "shelf"
    assert normalise("tennis ball") == "tennis ball"


# ---- the planner on a graph of one's own ---------------------------------------------------------


def calls(result):
    return [(c.skill, dict(c.args), c.target) for c in result.plan.calls]


@pytest.fixture(scope="module")
def offline():
    from skills.planner.planner import offline_planner

    return offline_planner()


def test_offline_plan_uses_listed_names(offline):
    r = offline.plan(
        "put the red cube in the kitchen into the trash can",
        flat(),
        start=SymbolicState("hallway/door"),
    )
    assert calls(r) == [
        ("navigate", {}, "hallway/rug"),
        ("pick", {"object": "red cube"}, "hallway/rug"),
        ("navigate", {}, "kitchen/corner"),
        ("place", {"object": "red cube", "receptacle": "bin"}, "kitchen/corner"),
    ]
    assert "task 3 receptacle: 'trash can' -> 'bin' (synonym)" in r.format()


def test_offline_plan_category_and_partial_names(offline):
    r = offline.plan("clean the trash in the hallway", flat(), start=SymbolicState("hallway/door"))
    assert calls(r)[1] == ("pick", {"object": "paper ball"}, "hallway/rug")
    assert calls(r)[-1] == (
        "place",
        {"object": "paper ball", "receptacle": "bin"},
        "kitchen/corner",
    )
    r = offline.plan("move the book to the top shelf", flat(), start=SymbolicState("hallway/door"))
    assert calls(r) == [
        ("navigate", {}, "study/shelf"),
        ("pick", {"object": "blue book"}, "study/shelf"),
        ("place", {"object": "blue book", "receptacle": "shelf"}, "study/shelf"),
    ]


def test_word_listed_nowhere_fails_before_any_search():
    searched = []

    def scorer(task, query, cands):
        searched.append(query)
        return [1.0] * len(cands)

    from skills.planner.offline import RuleDecomposer

    planner = Planner(RuleDecomposer(), FunctionScorer(scorer))
    with pytest.raises(PlanError, match="'sofa' is not listed at any waypoint.*no replan"):
        planner.plan("put the red cube on the sofa", flat())
    assert searched == []


def test_unlisted_at_the_chosen_waypoint_replans_elsewhere():
    """The scorer prefers the kitchen corner for the cube; it lists no cube, so the planner
    replans the query without it and lands at the hallway rug."""

    def scorer(task, query, cands):
        return [1.0 if "corner" in c.id or c.id == "kitchen" else 0.5 for c in cands]

    from skills.planner.offline import RuleDecomposer

    planner = Planner(RuleDecomposer(), FunctionScorer(scorer))
    r = planner.plan("pick up the red cube", flat(), start=SymbolicState("hallway/door"))
    assert calls(r)[-1] == ("pick", {"object": "red cube"}, "hallway/rug")
    # One replan: every waypoint that cannot ground the word leaves the search at once.
    assert r.replans == (
        "'red cube' is not listed at kitchen/corner, which lists 'bin', 'recycling bin' "
        "(no embedding model given); replanning 'red cube' among the waypoints that "
        "list it: ['hallway/rug']",
    )


def test_place_names_the_held_object():
    planner = Planner(None, FunctionScorer(lambda t, q, cs: [1.0] * len(cs)))  # type: ignore[arg-type]
    tasks = (Task("place", {"object": "the cube", "receptacle": "trash can"}, "bins"),)
    got, _ = planner.ground(tasks, flat(), start=SymbolicState("kitchen/door", "red cube"))
    assert got[-1] == SkillCall(
        "place", {"object": "red cube", "receptacle": "bin"}, "kitchen/corner", 0
    )
    with pytest.raises(PlanError, match="place of 'blue book' but the robot holds 'red cube'"):
        planner.ground(
            (Task("place", {"object": "blue book", "receptacle": "bin"}, "bins"),),
            flat(),
            start=SymbolicState("kitchen/door", "red cube"),
        )


class ScriptedLLM:
    """An LLM client that answers the decomposition with fixed tasks and scores by keywords."""

    def __init__(self, tasks):
        self.tasks = tasks

    def chat(self, messages, *, json_mode=False):
        user = messages[-1].content
        if user.startswith("Instruction:"):
            return json.dumps({"reasoning": "scripted", "tasks": self.tasks})
        place = user.split("Place sought: ")[1].split("\n")[0].lower().split()
        scores = {}
        for line in user.splitlines():
            if line.startswith("- id: "):
                nid = json.loads(line[6:].split(" (")[0])
                scores[nid] = sum(w in line.lower() for w in place) / len(place)
        return json.dumps({"scores": scores})


def test_llm_path_grounds_its_words():
    from skills.planner.fine import LLMScorer

    tasks = [
        {"skill": "navigate", "args": {}, "query": "red cube rug hallway"},
        {"skill": "pick", "args": {"object": "red cube in the hallway"}, "query": "red cube rug hallway"},
        {"skill": "navigate", "args": {}, "query": "bin corner kitchen"},
        {"skill": "place", "args": {"object": "cube", "receptacle": "garbage can"},
         "query": "bin corner kitchen"},
    ]  # fmt: skip
    client = ScriptedLLM(tasks)
    planner = Planner(LLMDecomposer(client), LLMScorer(client), REG)
    r = planner.plan("bin the cube", flat(), start=SymbolicState("hallway/door"))
    assert calls(r) == [
        ("navigate", {}, "hallway/rug"),
        ("pick", {"object": "red cube"}, "hallway/rug"),
        ("navigate", {}, "kitchen/corner"),
        ("place", {"object": "red cube", "receptacle": "bin"}, "kitchen/corner"),
    ]
    client.tasks = [{"skill": "pick", "args": {"object": "laptop"}, "query": "desk"}]
    with pytest.raises(PlanError, match="'laptop' is not listed at any waypoint"):
        planner.plan("get my laptop", flat())


def test_check_plan_rejects_unlisted_words():
    p = Plan(
        "x",
        (
            SkillCall("navigate", {}, "hallway/rug"),
            SkillCall("pick", {"object": "cube"}, "hallway/rug"),
        ),
    )
    assert check_plan(p, REG, flat(), SymbolicState("hallway/door")) == [
        "call 1 pick(object='cube') @ hallway/rug: object 'cube' is not listed at hallway/rug "
        "(lists ['red cube', 'paper ball'])"
    ]


# ---- the sim house's shipped graph -------------------------------------------------------------

HOUSE_GRAPH = Path(__file__).resolve().parents[3] / "envs" / "scenes" / "house_graph.json"


def test_house_plans_use_the_skills_words(offline):
    house = SceneGraph.load(HOUSE_GRAPH)
    (trash,) = house.waypoint("hallway/trash").objects
    start = SymbolicState("hallway/start")
    r = offline.plan("clean the trash in the hallway", house, start=start)
    assert calls(r)[:2] == [
        ("navigate", {}, "hallway/trash"),
        ("pick", {"object": trash}, "hallway/trash"),
    ]
    assert calls(r)[2][2] in ("kitchen/bin", "kitchen/second_bin")
    assert calls(r)[3][:2] == ("place", {"object": trash, "receptacle": "trash bin"})
    book = next(o for o in house.waypoint("living_room/shelf").objects if o.endswith("book"))
    r = offline.plan("put the book on the bookcase's middle shelf", house, start=start)
    assert calls(r) == [
        ("navigate", {}, "living_room/shelf"),
        ("pick", {"object": book}, "living_room/shelf"),
        ("place", {"object": book, "receptacle": "middle shelf"}, "living_room/shelf"),
    ]
    r = offline.plan("press the door opener", house, start=start)
    assert calls(r)[-1] == ("press_button", {"object": "door button"}, "hallway/button")


# ---- alternatives after a failure --------------------------------------------------------------


def test_alternatives_when_one_waypoint_lists_the_object():
    """Only the hallway rug lists the red cube; once it failed there, no replan can ground the
    pick, and the grounding says so and offers the nearest places and containers instead."""
    g = flat()
    alt = Grounder().alternatives("the red cube", g.waypoints, ["hallway/rug"])
    assert alt.others == () and alt.listed_at == ("hallway/rug",)
    assert "listed only at hallway/rug" in alt.why
    # Straight-line distances from the rug at (3, 0): kitchen door (3, 2), hallway door (0, 0),
    # study door (0, 2).
    assert [(p.waypoint, round(p.distance, 2)) for p in alt.nearby] == [
        ("kitchen/door", 2.0), ("hallway/door", 3.0), ("study/door", 3.61)
    ]  # fmt: skip
    assert [(p.waypoint, p.names) for p in alt.containers] == [
        ("kitchen/corner", ("bin", "recycling bin")), ("study/shelf", ("shelf",))
    ]  # fmt: skip
    err = NoAlternative(alt)
    assert isinstance(err, PlanError)
    assert "nearest other waypoints: kitchen/door (2.0 m)" in str(err)
    assert "kitchen/corner (4.1 m: bin, recycling bin)" in str(err)


def test_alternatives_list_the_other_waypoints_nearest_first():
    g = flat()
    moved = tuple(
        dataclasses.replace(w, objects=(*w.objects, "red cube"))
        if w.id in ("study/shelf", "kitchen/corner") else w
        for w in g.waypoints
    )  # fmt: skip
    alt = Grounder().alternatives("cube", moved, ["hallway/rug"])
    assert [(p.waypoint, p.names) for p in alt.others] == [
        ("kitchen/corner", ("red cube",)), ("study/shelf", ("red cube",))
    ]  # fmt: skip
    assert alt.nearby == () and alt.why == ""
    assert alt.message().startswith("'cube' is also listed at kitchen/corner (4.1 m: red cube)")


def test_alternatives_for_a_word_listed_nowhere():
    g = flat()
    alt = Grounder().alternatives("green book", g.waypoints, ["study/shelf"])
    assert alt.listed_at == () and "listed at no waypoint" in alt.why
    assert alt.nearby[0].waypoint == "study/door"  # from the failed waypoint (-1, 4)
    with pytest.raises(ValueError, match="attic"):
        Grounder().alternatives("cube", g.waypoints, ["attic"])
