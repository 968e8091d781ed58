"""WildLMa-Planner: hierarchical scene graph, coarse-to-fine planning, LLM backends, executor.

Imports only `skills.registry` and `skills.interface` of this project (no JAX, no skill code).
Each concept lives in the module that `_EXPORTS` names; `from skills.planner import Plan` still
works and imports only that module (PEP 562), so importing the package stays light.
"""

import importlib
from typing import Any

# Module of this package -> the public names it defines.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "builder": (
        "MappedStop",
        "SceneDescription",
        "SceneObject",
        "SceneRoom",
        "SceneWaypoint",
        "build_from_mapping",
        "export_scenes",
    ),
    "coarse": (
        "Decomposer",
        "Decomposition",
        "LLMDecomposer",
    ),
    "fine": (
        "FunctionScorer",
        "LLMScorer",
        "NodeScorer",
        "SearchResult",
        "bfs_search",
    ),
    "graph_nodes": (
        "AbstractNode",
        "SceneGraphError",
        "Waypoint",
    ),
    "llm": (
        "LLMClient",
        "LLMError",
        "LLMResponseError",
        "Message",
        "complete_json",
    ),
    "openai_client": (
        "OpenAICompatibleClient",
        "OpenAIConfig",
    ),
    "plan": (
        "Plan",
        "PlanError",
        "SkillCall",
        "Task",
        "check_plan",
        "parse_plan",
        "validate_plan",
    ),
    "planner": (
        "PlanResult",
        "Planner",
        "llm_planner",
        "offline_planner",
    ),
    "scene_graph": (
        "NodeView",
        "SceneGraph",
    ),
}
_HOMES = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'skills.planner' has no attribute {name!r}")
    return getattr(importlib.import_module(f"skills.planner.{_HOMES[name]}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOMES))
