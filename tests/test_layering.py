"""The import rule of the layout: envs <- runtime <- wbc <- skills <- experiments/notebooks.

Read from the source (AST), so a function-level import counts as much as a module-level one.
"""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OURS = ("envs", "runtime", "wbc", "skills", "experiments", "tests", "notebooks")
# What each package may import of ours (itself included).
ALLOWED = {
    "envs": {"envs"},
    "runtime": {"runtime", "envs.robot"},
    "wbc": {"envs", "runtime", "wbc"},
    "skills": {"envs", "runtime", "wbc", "skills"},
    "experiments": {"envs", "runtime", "wbc", "skills", "experiments"},
}


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
            # `from envs import robot` imports the module envs.robot
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return [(n, m) for n, m in out if m.split(".")[0] in OURS]


def _allowed(module: str, allowed: set[str]) -> bool:
    return any(module == a or module.startswith(a + ".") for a in allowed)


def _is_package_name(module: str) -> bool:
    """`from envs import robot` also yields "envs" itself; that names the package, not code."""
    return "." not in module


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_imports_point_one_way(package):
    problems = []
    for path in sorted((REPO / package).rglob("*.py")):
        for lineno, module in _imports(path):
            if package == "runtime" and module in ("envs",):
                continue  # `from envs import robot`: the robot module is checked on its own
            if _is_package_name(module) and module in ALLOWED[package]:
                continue
            if not _allowed(module, ALLOWED[package]):
                # `from envs.robot import X` yields "envs.robot.X": allowed through envs.robot
                if not any(module.startswith(a + ".") for a in ALLOWED[package]):
                    problems.append(f"{path.relative_to(REPO)}:{lineno} imports {module}")
    assert not problems, "\n".join(problems)


def test_planner_imports_only_its_allowed_layers():
    """skills/planner imports only skills.registry, skills.interface and wbc.command of ours."""
    allowed = {"skills.planner", "skills.registry", "skills.interface", "wbc.command"}
    problems = []
    for path in sorted((REPO / "skills" / "planner").rglob("*.py")):
        for lineno, module in _imports(path):
            if _is_package_name(module):
                continue
            if not any(module == a or module.startswith(a + ".") for a in allowed):
                problems.append(f"{path.relative_to(REPO)}:{lineno} imports {module}")
    assert not problems, "\n".join(problems)


def test_deploy_path_imports_no_trainer():
    """The deploy-time WBC modules import neither the PPO trainer nor optax (checked on the
    source; tests/wbc/test_controller.py checks sys.modules in a subprocess too)."""
    for rel in ("wbc/policy.py", "wbc/controller.py", "wbc/task/deploy.py"):
        mods = {m for _, m in _imports(REPO / rel)}
        text = (REPO / rel).read_text()
        assert not any(m.startswith("wbc.ppo.train") for m in mods), rel
        assert "import optax" not in text and "from optax" not in text, rel
