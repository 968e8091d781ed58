"""Table records: read from eval.json, round trip, bad input named, tables and ordering verdicts."""

import json

import pytest

from skills.eval.results import (
    PAPER,
    ResultsFormatError,
    SkillResult,
    average_rate,
    load_results,
    ordering,
    pooled,
    results_from_eval,
    success_table,
    write_results,
)


def _eval_json(tmp_path, task="button_press", splits=(("id", 18, 20), ("ood", 7, 20))):
    d = {
        "run": "runs/x",
        "task": task,
        "splits": {
            s: {"successes": k, "episodes": n, "completion_s_median": 4.0, "false_early_stops": 1}
            for s, k, n in splits
        },
    }
    path = tmp_path / f"{task}.json"
    path.write_text(json.dumps(d))
    return path


def _r(cell, k, n, task="t", split="id"):
    return SkillResult(cell=cell, task=task, split=split, successes=k, episodes=n, preset="cpu",
                       train_steps=4000)  # fmt: skip


def test_records_from_eval_and_round_trip(tmp_path):
    recs = results_from_eval(_eval_json(tmp_path), "clip_xattn", preset="cpu", train_steps=4000)
    assert [(r.split, r.successes, r.episodes) for r in recs] == [("id", 18, 20), ("ood", 7, 20)]
    assert recs[0].completion_s == 4.0 and recs[0].false_early_stops == 1
    assert recs[0].preset == "cpu" and recs[0].train_steps == 4000
    path = write_results(tmp_path / "out" / "t.json", "skills_main", recs, preset="cpu")
    meta, back = load_results(path)
    assert back == recs and meta["table"] == "skills_main" and meta["preset"] == "cpu"
    assert not list(path.parent.glob("*.tmp"))


def test_bad_input_is_named(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"run": "r", "task": "t"}')
    with pytest.raises(ResultsFormatError, match=r"bad.json.*'splits'"):
        results_from_eval(bad, "clip_xattn")
    bad.write_text('{"run": "r", "task": "t", "splits": {"id": {"episodes": 3}}}')
    with pytest.raises(ResultsFormatError, match=r"splits.id has no field 'successes'"):
        results_from_eval(bad, "clip_xattn")
    bad.write_text("{not json")
    with pytest.raises(ResultsFormatError, match="bad.json"):
        results_from_eval(bad, "clip_xattn")
    with pytest.raises(ResultsFormatError, match="binomial"):
        _r("a", 5, 3)
    path = write_results(tmp_path / "r.json", "skills_main", [_r("a", 1, 2)])
    doc = json.loads(path.read_text())
    doc["results"][0]["sucesses"] = 1
    path.write_text(json.dumps(doc))
    with pytest.raises(ResultsFormatError, match=r"results\[0\].*sucesses"):
        load_results(path)
    doc["version"] = 99
    path.write_text(json.dumps(doc))
    with pytest.raises(ResultsFormatError, match="version 99"):
        load_results(path)


def test_average_is_the_mean_of_rates_and_the_ci_pooled():
    recs = [_r("a", 10, 10, split="id"), _r("a", 0, 30, split="ood")]
    assert average_rate(recs) == pytest.approx(0.5)
    assert pooled(recs) == (10, 40)
    table = success_table(recs + [_r("b", 1, 10)], ["a", "b", "c"], {"a": 71.2})
    lines = table.strip().splitlines()
    assert lines[0].startswith("| method | t I.D. | t O.O.D. |")
    assert (
        "| 10/10 (100%; 0.72–1.00) | 0/30 (0%; 0.00–0.11) | 50.0% (0.14–0.40; 2 of 2) | cpu 4000 | 71.2 % |"
        in lines[2]
    )
    assert "| 1/10 (10%; " in lines[3] and "| not run |" in lines[3]  # b has no O.O.D.
    assert lines[4].count("not run") == 3 and "| – | – |" in lines[4]  # c: nothing


def test_ordering_verdicts():
    assert ordering([_r("a", 18, 20), _r("b", 3, 20)], "a", "b").endswith("holds")
    assert ordering([_r("a", 3, 20), _r("b", 18, 20)], "a", "b").endswith("reversed")
    assert "not resolved" in ordering([_r("a", 10, 20), _r("b", 8, 20)], "a", "b")
    # only the task-splits both ran count
    mixed = [_r("a", 18, 20), _r("b", 3, 20), _r("a", 0, 20, split="ood")]
    assert ordering(mixed, "a", "b").endswith("holds")
    assert "not compared" in ordering([_r("a", 1, 2)], "a", "b")


def test_paper_numbers_name_known_cells():
    from skills.eval.results import CELL_LABELS

    for table, cells in PAPER.items():
        assert set(cells) <= set(CELL_LABELS), table
