"""runtime installs without trainers: it imports with flax/optax/orbax/tyro/mjx made unimportable."""

import os
import subprocess
import sys
import textwrap

BLOCKED = ("flax", "optax", "orbax", "tyro", "mujoco.mjx", "chex", "wbc", "skills", "experiments")

CODE = textwrap.dedent(
    """
    import importlib.abc, sys
    BLOCKED = {blocked!r}

    class Blocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if any(name == b or name.startswith(b + ".") for b in BLOCKED):
                raise ImportError(f"blocked for this test: {{name}}")
            return None

    sys.meta_path.insert(0, Blocker())
    import runtime, runtime.artifact, runtime.manifest, runtime.safety, runtime.loop, runtime.clock
    import runtime.robot_io, runtime.drivers.sim, runtime.drivers.stub, runtime.drivers.unitree
    import runtime.policy, runtime.skill, runtime.tokenizer
    ours = sorted({{m.split(".")[0] for m in sys.modules}} & {{"envs", "wbc", "skills"}})
    envs = sorted(m for m in sys.modules if m.startswith("envs"))
    assert envs == ["envs", "envs.robot"], envs
    # The blocker works: a blocked import really fails here.
    try:
        import flax  # noqa: F401
    except ImportError:
        print("ok", ours)
    """
)


def test_runtime_imports_without_trainers():
    code = CODE.format(blocked=BLOCKED)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=os.getcwd(), env={**os.environ, "JAX_PLATFORMS": "cpu"})  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip() == "ok ['envs']", r.stdout
