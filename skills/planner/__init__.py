"""WildLMa-Planner: hierarchical scene graph, coarse-to-fine planning, LLM backends, executor.

Imports only `skills.registry` and `skills.interface` of this project (no JAX, no skill code).
"""

from skills.planner.builder import (
    MappedStop,
    SceneDescription,
    SceneObject,
    SceneRoom,
    SceneWaypoint,
    build_from_mapping,
    export_scenes,
)
from skills.planner.coarse import Decomposer, Decomposition, LLMDecomposer
from skills.planner.fine import FunctionScorer, LLMScorer, NodeScorer, SearchResult, bfs_search
from skills.planner.graph_nodes import AbstractNode, SceneGraphError, Waypoint
from skills.planner.llm import LLMClient, LLMError, LLMResponseError, Message, complete_json
from skills.planner.openai_client import OpenAICompatibleClient, OpenAIConfig
from skills.planner.plan import (
    Plan,
    PlanError,
    SkillCall,
    Task,
    check_plan,
    parse_plan,
    validate_plan,
)
from skills.planner.planner import Planner, PlanResult, llm_planner, offline_planner
from skills.planner.scene_graph import NodeView, SceneGraph

__all__ = [
    "AbstractNode",
    "Decomposer",
    "Decomposition",
    "FunctionScorer",
    "LLMClient",
    "LLMDecomposer",
    "LLMError",
    "LLMResponseError",
    "LLMScorer",
    "MappedStop",
    "Message",
    "NodeScorer",
    "NodeView",
    "OpenAICompatibleClient",
    "OpenAIConfig",
    "Plan",
    "PlanError",
    "PlanResult",
    "Planner",
    "SceneDescription",
    "SceneGraph",
    "SceneGraphError",
    "SceneObject",
    "SceneRoom",
    "SceneWaypoint",
    "SearchResult",
    "SkillCall",
    "Task",
    "Waypoint",
    "bfs_search",
    "build_from_mapping",
    "check_plan",
    "complete_json",
    "export_scenes",
    "llm_planner",
    "offline_planner",
    "parse_plan",
    "validate_plan",
]
