"""`experiments/ablate.py` end to end at smoke size (one real demonstration, every cell trained
and evaluated closed loop), and the skill notebooks executed headless on what it wrote."""

import dataclasses
import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import nbformat  # noqa: E402
import pytest  # noqa: E402
from nbclient import NotebookClient  # noqa: E402

from experiments import ablate  # noqa: E402
from experiments.cli import ControllerArgs  # noqa: E402
from experiments.collect_demos import CollectConfig, collect  # noqa: E402
from skills.eval.results import load_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DECOUPLED = ControllerArgs(controller="decoupled")  # the demos' controller: no WBC compile


def _smoke(root: Path, table: str, cells: str | None = None, **kw) -> ablate.AblateConfig:
    return ablate.AblateConfig(
        table=table, preset="smoke", tasks="button_press", cells=cells,
        data_root=root / "demos", out=root / "runs", results=root / "results" / f"{table}.json",
        steps=20, episodes=1, max_seconds=0.4, videos=0, control=DECOUPLED, **kw,
    )  # fmt: skip


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    root = tmp_path_factory.mktemp("ablate")
    collect(CollectConfig(task="button_press", episodes=1, seed=5,
                          out=root / "demos" / "button_press_id", image_size=32, record_hz=25.0,
                          progress=False, control=DECOUPLED))  # fmt: skip
    logs = []
    ablate.main(_smoke(root, "skills_main"), log=logs.append)
    # the WildLMa and no-cross-attention cells were evaluated above: only the head-only trains
    ablate.main(_smoke(root, "skills_ablation", "clip_xattn,clip_no_xattn,clip_xattn_head"),
                log=logs.append)  # fmt: skip
    return root, logs


def test_every_cell_is_trained_and_evaluated_once(tables):
    root, logs = tables
    meta, recs = load_results(root / "results" / "skills_main.json")
    assert meta["preset"] == "smoke" and meta["episodes_per_split"] == 1
    assert {(r.cell, r.split) for r in recs} == {
        (c, s) for c in ("clip_xattn", "act_e2e", "clip_no_xattn") for s in ("id", "ood")
    }
    assert all(r.episodes == 1 and r.train_steps == 20 and r.preset == "smoke" for r in recs)
    for cell in ("clip_xattn", "act_e2e", "clip_no_xattn", "clip_xattn_head"):
        runs = list((root / "runs" / "button_press" / cell / "runs").iterdir())
        assert len(runs) == 1, cell  # never trained twice
        cfg = json.loads((runs[0] / "config.json").read_text())
        assert cfg["train_backbone"] is (cell == "act_e2e"), cell
        assert cfg["cross_attention"] is (cell in ("clip_xattn", "clip_xattn_head")), cell
    assert sum("evaluated before" in line for line in logs) == 2
    _, abl = load_results(root / "results" / "skills_ablation.json")
    assert {r.cell for r in abl} == {"clip_xattn", "clip_no_xattn", "clip_xattn_head"}


def test_existing_runs_and_merging(tables):
    root, _ = tables
    path = root / "results" / "skills_ablation.json"
    cell_dir = root / "runs" / "button_press" / "clip_xattn"
    cfg = _smoke(root, "skills_ablation", "clip_xattn_wrist",
                 existing=(f"button_press:clip_xattn_wrist={cell_dir}",))  # fmt: skip
    ablate.main(cfg, log=lambda *a: None)
    _, recs = load_results(path)
    assert {r.cell for r in recs} == {"clip_xattn", "clip_no_xattn", "clip_xattn_head",
                                      "clip_xattn_wrist"}  # fmt: skip
    assert not (root / "runs" / "button_press" / "clip_xattn_wrist").exists()
    wrist = [r for r in recs if r.cell == "clip_xattn_wrist"]
    ours = [r for r in recs if r.cell == "clip_xattn"]
    assert [r.successes for r in wrist] == [r.successes for r in ours]
    with pytest.raises(FileNotFoundError, match="no eval.json"):
        ablate.main(_smoke(root, "skills_main", "clip_xattn",
                           existing=(f"button_press:clip_xattn={root}",)))  # fmt: skip


def test_config_errors_name_the_flag():
    with pytest.raises(ValueError, match="unknown table 'skills_mian'"):
        ablate.AblateConfig(table="skills_mian")
    with pytest.raises(ValueError, match=r"--cells: unknown \['clip'\]"):
        ablate.AblateConfig(cells="clip_xattn,clip")
    with pytest.raises(ValueError, match="expected TASK:CELL=RUN"):
        ablate.AblateConfig(existing=("button_press=runs/x",))
    with pytest.raises(ValueError, match="unknown cell 'act'"):
        ablate.AblateConfig(existing=("button_press:act=runs/x",))


def test_cpu_cells_use_the_cpu_presets(tmp_path):
    cfg = ablate.AblateConfig(table="skills_ablation", data_root=tmp_path, out=tmp_path / "o")
    act = ablate.train_config(
        dataclasses.replace(cfg, table="skills_main"), "ground_grasp", "act_e2e"
    )
    assert act.preset == "cpu-e2e" and act.train_backbone and not act.cross_attention
    assert (
        act.data == tmp_path / "ground_grasp_id"
        and act.runs_dir == tmp_path / "o/ground_grasp/act_e2e/runs"
    )
    frozen = ablate.train_config(cfg, "button_press", "resnet18_frozen")
    assert frozen.preset == "cpu" and frozen.backbone == "resnet18" and frozen.image_size == 128
    head = ablate.train_config(cfg, "button_press", "clip_xattn_head")
    assert head.camera_tuple == ("head",) and head.cross_attention and head.uses_sim_clip
    assert (
        ablate.train_config(dataclasses.replace(cfg, steps=7), "t", "clip_xattn").train.steps == 7
    )


@pytest.mark.parametrize("name", ["skills_main", "skills_ablation"])
def test_notebook_executes(tables, name, monkeypatch):
    root, _ = tables
    monkeypatch.setenv("SKILL_RESULTS_DIR", str(root / "results"))
    monkeypatch.setenv("SKILL_FIGURES_DIR", str(root / "figures" / name))
    monkeypatch.setenv("SKILL_DEMO_EPISODE", str(root / "demos/button_press_id/episode_0.hdf5"))
    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
    ).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    tables_md = [
        o["data"]["text/markdown"] for o in outputs if "text/markdown" in o.get("data", {})
    ]
    assert tables_md and all("| button_press I.D. | button_press O.O.D. |" in t for t in tables_md)
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == (1 if name == "skills_main" else 2)
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert str(root / "results") in text and "on 2 task-split(s)" in text
