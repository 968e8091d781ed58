"""experiments/plan.py end to end: offline, and the LLM planner against a local chat server."""

import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from skills.planner.llm import LLMResponseError
from skills.planner.openai_client import OpenAICompatibleClient, OpenAIConfig
from skills.planner.plan import PlanError
from skills.planner.planner import llm_planner
from skills.planner.prompts import COARSE_SYSTEM, SCORE_SYSTEM

ROOT = Path(__file__).resolve().parents[3]


def load_cli():
    return importlib.import_module("experiments.plan")


def fake_llm(tasks, reply):
    """A chat server that decomposes into `tasks` and scores nodes by keyword overlap."""

    def answer(req):
        system, user = req["messages"][0]["content"], req["messages"][-1]["content"]
        if system.startswith(COARSE_SYSTEM[:40]):
            content = json.dumps(
                {"reasoning": "walk there, grab it, walk to the bin, drop it", "tasks": tasks}
            )
        elif system.startswith(SCORE_SYSTEM[:40]):
            place = re.search(r"Place sought: (.*)", user).group(1).lower().split()
            scores = {}
            for m in re.finditer(r'- id: "([^"]+)" \((.*)', user):
                text = m.group(2).lower()
                scores[m.group(1)] = round(sum(w in text for w in place) / len(place), 3)
            content = json.dumps({"scores": scores})
        else:
            return 400, b"{}", 0.0
        return 200, reply(content), 0.0

    return answer


TRASH_TASKS = [
    {"skill": "navigate", "args": {}, "query": "trash hallway", "text": "navigate to the hallway"},
    {
        "skill": "pick",
        "args": {"object": "trash"},
        "query": "trash hallway",
        "text": "pick up the trash",
    },
    {"skill": "navigate", "args": {}, "query": "trash bin", "text": "navigate to the trash bin"},
    {
        "skill": "place",
        "args": {"object": "trash", "receptacle": "trash bin"},
        "query": "trash bin",
        "text": "place the trash in the bin",
    },
]


def test_cli_offline_prints_plan_and_trace(capsys):
    cli = load_cli()
    assert cli.main(["clean the trash in the hallway"]) == 0
    out = capsys.readouterr().out
    assert "search 'trash in the hallway' -> hallway/middle" in out
    assert re.search(r"0\.\d{3}  hallway \*", out)  # room scores in the trace
    assert "3. place(object='trash', receptacle='trash bin') @ kitchen/bin" in out


def test_cli_llm_backend(chat_server, reply, capsys):
    srv = chat_server(fake_llm(TRASH_TASKS, reply))
    cli = load_cli()
    assert (
        cli.main(
            ["clean the trash in the hallway", "--llm", srv.base_url, "--model", "m", "--json"]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    calls = [(c["skill"], c["target"]) for c in out["plan"]["calls"]]
    assert calls == [
        ("navigate", "hallway/middle"),
        ("pick", "hallway/middle"),
        ("navigate", "kitchen/bin"),
        ("place", "kitchen/bin"),
    ]
    assert out["reasoning"].startswith("walk there")
    assert out["searches"][0]["levels"][2]["expanded"] == ["hallway"]
    # One decomposition request, then one scoring request per scored level of each distinct query.
    assert len(srv.requests) == 1 + 2 * 2
    assert all(r["model"] == "m" for r in srv.requests)
    coarse = srv.requests[0]["messages"]
    assert "Think step by step" in coarse[0]["content"]  # chain-of-thought prompt
    assert "- place(object, receptacle):" in coarse[0]["content"]  # the library, with text args
    assert coarse[-1]["content"] == 'Instruction: "clean the trash in the hallway"'
    scoring = srv.requests[1]["messages"][-1]["content"]
    assert "Place sought: trash hallway" in scoring and 'id: "kitchen" (room' in scoring


def test_llm_plan_naming_unknown_skill_is_rejected(chat_server, reply, home):
    bad = [*TRASH_TASKS[:2], {"skill": "teleport", "args": {}, "query": "bin", "text": "beam up"}]
    srv = chat_server(fake_llm(bad, reply))
    planner = llm_planner(OpenAICompatibleClient(OpenAIConfig(base_url=srv.base_url)))
    with pytest.raises(PlanError, match="unknown skill 'teleport'"):
        planner.plan("clean the trash in the hallway", home)


def test_llm_scores_missing_a_node_is_an_error(chat_server, reply, home):
    def answer(req):
        if req["messages"][0]["content"].startswith(COARSE_SYSTEM[:40]):
            return 200, reply(json.dumps({"tasks": TRASH_TASKS})), 0.0
        return 200, reply('{"scores": {"hallway": 0.9}}'), 0.0

    srv = chat_server(answer)
    planner = llm_planner(OpenAICompatibleClient(OpenAIConfig(base_url=srv.base_url)))
    with pytest.raises(LLMResponseError, match="no valid score for node 'kitchen'"):
        planner.plan("clean the trash in the hallway", home)


def test_cli_simulate_and_bad_graph(tmp_path, capsys):
    cli = load_cli()
    code = cli.main(["clean the trash in the hallway", "--simulate", "--start", "hallway/entrance"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "navigate() @ kitchen/bin  attempt 0: success (arrived)" in out
    bad = tmp_path / "g.json"
    bad.write_text(
        '{"format": "wildlma-scene-graph", "version": 1, "nodes": [], '
        '"waypoints": [], "edges": [["a", "b"]]}'
    )
    assert cli.main(["go to the kitchen", "--graph", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "edge 0 ('a', 'b') names unknown node 'a'" in err


def test_cli_runs_as_a_script():
    r = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "plan.py"), "go to the office", "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["plan"]["calls"][0]["target"].startswith("office/")


def test_cli_unparseable_instruction_is_a_clear_error(capsys):
    assert load_cli().main(["make me a sandwich"]) == 2
    err = capsys.readouterr().err
    assert "cannot parse 'make me a sandwich'" in err and "LLM backend" in err
