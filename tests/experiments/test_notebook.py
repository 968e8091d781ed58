"""`notebooks/wbc_training.ipynb` runs headless (nbclient) against a fresh smoke training run.

The module fixture trains `experiments/train_wbc.py`'s `smoke()` preset into a temporary folder
(without its video and periodic eval, which the notebook does not show), then runs
`experiments/eval_wbc.py RUN_DIR --preset smoke` in this process (its eager env ops are warm from the
training, which saves a minute over the kernel doing it); the notebook then reads that
evaluation, so its kernel compiles nothing.
"""

import dataclasses
import importlib
import json
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "notebooks" / "wbc_training.ipynb"


def _load(name: str):
    return importlib.import_module(f"experiments.{name}")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    train_wbc = _load("train_wbc")
    cfg = train_wbc.smoke()
    cfg = dataclasses.replace(
        cfg,
        run_root=str(tmp_path_factory.mktemp("runs")),
        video=False,
        ppo=dataclasses.replace(cfg.ppo, eval_interval=0),
    )
    run_dir = train_wbc.run(cfg, progress=False)
    assert _load("eval_wbc").main([str(run_dir), "--preset", "smoke"]) == 0
    return run_dir


def test_notebook_executes(smoke_run, monkeypatch):
    eval_dir = smoke_run / "eval"
    for name in ("eval.json", "eval.md", "workspace.png"):
        assert (eval_dir / name).exists(), name
    result = json.loads((eval_dir / "eval.json").read_text())
    assert [m["mode"] for m in result["modes"]] == ["whole_body", "decoupled", "arm_only"]
    assert result["modes"][0]["ee_pos_err_cm"]["n"] > 0

    monkeypatch.setenv("WBC_RUN_DIR", str(smoke_run))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
    ).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 4  # reward, reward terms, tracking, workspace
    tables = [o["data"]["text/markdown"] for o in outputs if "text/markdown" in o.get("data", {})]
    assert len(tables) == 1 and "| whole_body |" in tables[0] and "| arm_only |" in tables[0]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert str(smoke_run) in text
    assert (smoke_run / "plots" / "reward.png").exists()
