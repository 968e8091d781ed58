"""`experiments/teleop_modes.py` end to end at smoke size (every mode, one short floor episode),
the results library on hand-made records, and `notebooks/teleop_modes.ipynb` executed headless
on what the smoke run wrote."""

import json
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from experiments import teleop_modes
from skills.eval.results import ResultsFormatError
from skills.eval.teleop_modes import (
    ModeEpisode,
    load_modes_results,
    modes_table,
    paper_orderings,
    summarize_cell,
    time_ordering,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("teleop_modes")
    cfg = teleop_modes.PRESETS["smoke"]()
    teleop_modes.main(
        teleop_modes.TeleopModesConfig(**{**cfg.__dict__, "preset": "smoke", "out": out}),
        log=lambda *a: None,
    )
    return out / "teleop_modes.json"


def test_smoke_run_records_every_mode_on_the_same_seed(smoke):
    raw = json.loads(smoke.read_text())
    assert set(raw["summaries"]) == {f"{m}/ground_grasp/id" for m in teleop_modes.MODES}
    meta, eps = load_modes_results(smoke)
    assert meta["preset"] == "smoke" and meta["episodes_per_cell"] == 1
    assert [e.mode for e in eps] == list(teleop_modes.MODES) and {e.seed for e in eps} == {0}
    by_mode = {e.mode: e for e in eps}
    assert by_mode["decoupled"].body_pose == (-0.18, 0.35)  # floor target: lowered, pitched
    assert by_mode["whole_body"].body_pose is None and by_mode["arm_only"].arm_start_s == 0.0
    assert all(e.episode_s == pytest.approx(1.0) for e in eps)  # --max-seconds of the preset


def _ep(mode, success, t=None, arm=0.0, task="ground_grasp", seed=0):
    return ModeEpisode(mode=mode, task=task, split="id", seed=seed, target_height_m=0.03,
                       success=success, completion_s=t, episode_s=12.0, arm_start_s=arm)  # fmt: skip


def test_summaries_table_and_orderings_on_hand_made_records():
    eps = [_ep("whole_body", True, 8.0 + i, seed=i) for i in range(10)]
    eps += [_ep("decoupled", i < 2, 20.0 + i if i < 2 else None, 2.3, seed=i) for i in range(10)]
    eps += [_ep("arm_only", False, seed=i) for i in range(10)]
    s = summarize_cell([e for e in eps if e.mode == "decoupled"])
    assert (s["successes"], s["episodes"], s["completion_s_median"]) == (2, 10, 20.5)
    assert s["success_ci95"] == [0.0567, 0.5098]  # Wilson, 2 of 10
    table = modes_table(eps)
    assert "| whole-body (learned WBC) | 10/10 (100%; 0.72–1.00), 12.5 s | 95 %, 21.9 s |" in table
    assert "0/10 (0%; 0.00–0.28), – | 0 % |" in table
    success_wd, success_da, time_wd = paper_orderings(eps)
    assert success_wd.endswith(": holds")
    assert success_da.endswith("not resolved (the 95 % intervals overlap)")  # 2/10 vs 0/10
    assert time_wd.endswith("faster holds")
    assert time_ordering(eps, "decoupled", "whole_body", "ground_grasp").endswith("reversed")
    with pytest.raises(ResultsFormatError, match="must be given exactly for successes"):
        _ep("whole_body", True, None)
    with pytest.raises(ResultsFormatError, match="unknown mode 'vr'"):
        _ep("vr", False)


def test_config_errors_name_the_flag():
    with pytest.raises(ValueError, match=r"--modes: unknown \['vr'\]"):
        teleop_modes.TeleopModesConfig(modes=("vr",))
    with pytest.raises(ValueError, match=r"--tasks: unknown \['door_open'\]"):
        teleop_modes.TeleopModesConfig(tasks=("door_open",))


def test_notebook_executes(smoke, tmp_path, monkeypatch):
    monkeypatch.setenv("TELEOP_RESULTS", str(smoke))
    monkeypatch.setenv("TELEOP_FIGURES_DIR", str(tmp_path / "figures"))
    nb = nbformat.read(ROOT / "notebooks" / "teleop_modes.ipynb", as_version=4)
    NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
    ).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    md = [o["data"]["text/markdown"] for o in outputs if "text/markdown" in o.get("data", {})]
    assert any("| ground (ground_grasp, I.D.) | paper: ground grasp |" in t for t in md)
    assert len([o for o in outputs if "image/png" in o.get("data", {})]) == 1
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert str(smoke) in text and "success: whole_body 0/1" in text
