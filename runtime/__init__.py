"""The deploy runtime: load exported artifacts and run them on a robot through a driver, safely.

Depends on numpy, mujoco (C), jax/jaxlib, flatbuffers and safetensors, and of this repo only on
`envs.robot` (names, limits, default pose); never on a trainer (flax, optax, orbax, tyro, mjx).
"""

from runtime.artifact import Artifact, ArtifactFields, Function, load, write_artifact
from runtime.manifest import ArtifactError, Manifest

__all__ = [
    "Artifact",
    "ArtifactError",
    "ArtifactFields",
    "Function",
    "Manifest",
    "load",
    "write_artifact",
]
