"""The exported artifact: a folder of `jax.export` blobs, safetensors weights, golden pairs and a
manifest, its writer (`write_artifact`, all an exporter calls) and its loader (`load`).

The loader trusts nothing: it re-hashes every file, checks the schema, the jax window, the
calling convention and the platform, compares the manifest's signatures to the blobs' own avals
and the weights' shapes to the blobs' parameters, and re-runs the golden inputs. Any failure is
an `ArtifactError` naming the file and the field, raised before a robot moves.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import re
from collections.abc import Mapping
from pathlib import Path

import jax
import jaxlib
import numpy as np
from jax import export
from safetensors.numpy import load_file, save_file

from runtime.manifest import (
    MANIFEST_FILE,
    SCHEMA_VERSION,
    ArtifactError,
    BuildInfo,
    CameraSpec,
    ChunkSpec,
    FunctionSpec,
    Manifest,
    RobotSpec,
    SafetySpec,
    TensorSpec,
    from_json,
    to_json,
)

Arrays = Mapping[str, np.ndarray]


@dataclasses.dataclass(frozen=True)
class ArtifactFields:
    """What only the exporter knows; the writer derives the rest from the blobs."""

    kind: str
    name: str
    git_commit: str
    config_hash: str
    entry: str
    robot: RobotSpec | None = None
    safety: SafetySpec | None = None  # required with `robot`: the deploy limits
    cameras: tuple[CameraSpec, ...] = ()
    chunking: ChunkSpec | None = None
    jax_window: tuple[str, str] | None = None  # default: [this jax, two minor versions on)
    golden_atol: float = 1e-5
    golden_rtol: float = 1e-5
    extra_files: tuple[str, ...] = ()  # e.g. a tokenizer vocabulary, already copied into the dir


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def config_hash(config: Mapping) -> str:
    """sha256 of a config's canonical JSON (sorted keys, no spaces): `BuildInfo.config_hash`."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def version_tuple(version: str) -> tuple[int, ...]:
    """'0.10.2' -> (0, 10, 2); suffixes such as '.dev20260101' or 'rc1' are ignored."""
    parts = re.findall(r"\d+", version.split("+")[0])[:3]
    return tuple(int(p) for p in parts) + (0,) * (3 - len(parts))


def default_jax_window() -> tuple[str, str]:
    major, minor, _ = version_tuple(jax.__version__)
    return jax.__version__, f"{major}.{minor + 2}.0"


def _signature(exp: export.Exported) -> tuple[dict, dict, dict]:
    """(params, inputs, outputs) avals of an `f(params, inputs) -> outputs` export."""
    try:
        (params, inputs), kwargs = jax.tree_util.tree_unflatten(exp.in_tree, exp.in_avals)
        outputs = jax.tree_util.tree_unflatten(exp.out_tree, exp.out_avals)
    except (TypeError, ValueError):
        params = inputs = outputs = kwargs = None
    flat = [params, inputs, outputs]
    if kwargs or not all(isinstance(d, dict) for d in flat):
        raise ValueError(
            f"{exp.fun_name}: export f(params: dict, inputs: dict) -> dict of arrays "
            f"(got in_tree {exp.in_tree}, out_tree {exp.out_tree})"
        )
    for d in flat:
        for key, leaf in d.items():
            if not isinstance(key, str) or not hasattr(leaf, "shape"):
                raise ValueError(f"{exp.fun_name}: entry {key!r} must be a str-keyed array")
    return params, inputs, outputs


def _specs(avals: Mapping) -> tuple[TensorSpec, ...]:
    def dim(d):
        return int(d) if isinstance(d, int) else str(d)

    return tuple(
        TensorSpec(name, tuple(dim(d) for d in a.shape), str(a.dtype))
        for name, a in sorted(avals.items())
    )


def full_precision(fn):
    """Run `fn` with every float32 matmul and convolution at full precision (exporters wrap
    themselves in it, so the golden pairs they record come from the same function they export).

    Why: at JAX's default precision a float32 dot on an NVIDIA GPU runs as TF32 (10 mantissa
    bits): an artifact whose golden pairs were recorded on the CPU missed them on an H100 by
    3e-4 (WBC joint targets) and 5e-4 (skill actions), 30x the 1e-5 parity bar, and the loader
    refused it. The precision is an attribute of each dot in the StableHLO, so it travels with
    the blob and every platform computes the same function.
    """

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.default_matmul_precision("highest"):
            return fn(*args, **kwargs)

    return wrapped


@full_precision
def export_function(fn, platforms: tuple[str, ...], *arg_specs) -> export.Exported:
    """`jax.export` of `jax.jit(fn)` for `platforms` at full matmul precision (`full_precision`)."""
    return export.export(jax.jit(fn), platforms=platforms)(*arg_specs)


def write_artifact(
    directory: str | Path,
    exported: Mapping[str, export.Exported],
    weights: Mapping[str, Arrays],
    fields: ArtifactFields,
    golden: Mapping[str, tuple[Arrays, Arrays]],
) -> Manifest:
    """Write blobs, weights and golden pairs for each function, then the manifest, into `directory`.

    Args:
      exported: function name -> `jax.export.export(jit(f))(params_specs, input_specs)`.
      weights: function name -> the `params` dict (flat name -> array) for that function.
      golden: function name -> (inputs, expected outputs); checked here on the current backend
        when the blob was exported for it, and again by every `load`.
    Returns:
      The manifest written.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    if set(exported) != set(weights) or set(exported) != set(golden):
        raise ValueError("exported, weights and golden need the same function names")
    platforms = {tuple(e.platforms) for e in exported.values()}
    if len(platforms) != 1:
        raise ValueError(f"all functions must be exported for the same platforms, got {platforms}")
    functions = {}
    for fname, exp in exported.items():
        params, inputs, outputs = _signature(exp)
        (out / f"{fname}.jax").write_bytes(exp.serialize())
        save_file(
            # np.asarray(order="C"), not np.ascontiguousarray: the latter returns a 0-d (scalar)
            # weight as shape (1,), which the blob's parameter aval then refuses at load.
            {k: np.asarray(v, order="C") for k, v in weights[fname].items()},
            str(out / f"{fname}.safetensors"),
        )
        g_in, g_out = golden[fname]
        if export.default_export_platform() in exp.platforms:
            call = functools.partial(exp.call, dict(weights[fname]))
            _check_golden(
                call, g_in, g_out, fields.golden_atol, fields.golden_rtol, f"{fname} (at write)"
            )
        np.savez(
            out / f"{fname}.golden.npz",
            **{f"in/{k}": np.asarray(v) for k, v in g_in.items()},
            **{f"out/{k}": np.asarray(v) for k, v in g_out.items()},
        )
        functions[fname] = FunctionSpec(
            blob=f"{fname}.jax",
            weights=f"{fname}.safetensors",
            golden=f"{fname}.golden.npz",
            params=_specs(params),
            inputs=_specs(inputs),
            outputs=_specs(outputs),
            golden_atol=fields.golden_atol,
            golden_rtol=fields.golden_rtol,
        )
    files = [p for f in functions.values() for p in (f.blob, f.weights, f.golden)]
    files += list(fields.extra_files)
    first = next(iter(exported.values()))
    manifest = Manifest(
        schema_version=SCHEMA_VERSION,
        kind=fields.kind,  # type: ignore[arg-type]
        name=fields.name,
        entry=fields.entry,
        build=BuildInfo(
            git_commit=fields.git_commit,
            config_hash=fields.config_hash,
            jax_version=jax.__version__,
            jaxlib_version=jaxlib.__version__,
            jax_window=fields.jax_window or default_jax_window(),
            serialization_version=_serialization_version(),
            calling_convention_version=first.calling_convention_version,
            platforms=tuple(first.platforms),
        ),
        functions=functions,
        files={name: sha256(out / name) for name in sorted(files)},
        robot=fields.robot,
        safety=fields.safety,
        cameras=fields.cameras,
        chunking=fields.chunking,
    )
    text = to_json(manifest)
    from_json(text, str(out / MANIFEST_FILE))  # the writer refuses what the loader would refuse
    (out / MANIFEST_FILE).write_text(text)
    return manifest


def _serialization_version() -> int:
    from jax._src.export import serialization  # no public name for the schema version

    return int(serialization._SERIALIZATION_VERSION)


def _check_golden(call, g_in, g_out, atol, rtol, where) -> None:
    """`call(inputs) -> outputs` must reproduce every golden output within (atol, rtol)."""
    got = call(dict(g_in))
    for name, want in g_out.items():
        if name not in got:
            raise ArtifactError(where, f"golden.out/{name}", "not an output of the function")
        have = np.asarray(got[name])
        if have.shape != np.shape(want) or not np.allclose(have, want, atol=atol, rtol=rtol):
            err = np.max(np.abs(have - want)) if have.shape == np.shape(want) else "shape"
            raise ArtifactError(where, f"out/{name}", f"golden mismatch (max |err| {err})")


def _device(platform: str) -> jax.Device:
    """The first device of an export platform name ("cpu", "cuda", "rocm", "tpu")."""
    try:
        return jax.devices(platform)[0]
    except RuntimeError:
        if platform in ("cuda", "rocm"):  # jax may name both backends "gpu"
            return jax.devices("gpu")[0]
        raise


class Function:
    """One loaded exported function, called as `fn(inputs) -> outputs` with its weights bound.

    Weights live on the device once; each call commits its inputs to the same device, so the
    exported module runs where `load(platform=...)` asked, whatever jax's default backend is.
    """

    def __init__(
        self,
        name: str,
        spec: FunctionSpec,
        exp: export.Exported,
        params: Arrays,
        device: jax.Device,
    ):
        self.name, self.spec, self.exported, self.device = name, spec, exp, device
        self._params = {k: jax.device_put(v, device) for k, v in params.items()}
        self._call = jax.jit(exp.call)

    def __call__(self, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        check_inputs(self.spec, inputs, f"{self.name} call")
        args = {k: jax.device_put(np.asarray(v), self.device) for k, v in inputs.items()}
        out = self._call(self._params, args)
        return {k: np.asarray(v) for k, v in out.items()}


def check_inputs(spec: FunctionSpec, inputs: Mapping, where: str) -> None:
    """Names, dtypes and shapes against the spec; one symbol must bind to one size."""
    names = {t.name for t in spec.inputs}
    if set(inputs) != names:
        raise ArtifactError(where, "inputs", f"expected {sorted(names)}, got {sorted(inputs)}")
    bound: dict[str, int] = {}
    for t in spec.inputs:
        x = np.asarray(inputs[t.name])
        ok = x.ndim == len(t.shape) and str(x.dtype) == t.dtype
        for want, have in zip(t.shape, x.shape, strict=False):
            ok = ok and (
                bound.setdefault(want, have) == have if isinstance(want, str) else want == have
            )
        if not ok:
            raise ArtifactError(
                where,
                f"inputs.{t.name}",
                f"expected {t.dtype}{list(t.shape)}, got {x.dtype}{list(x.shape)}",
            )


@dataclasses.dataclass(frozen=True)
class Artifact:
    """A loaded artifact: `artifact(inputs)` runs the entry function; `functions` has them all."""

    directory: Path
    manifest: Manifest
    functions: dict[str, Function]

    def __call__(self, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return self.functions[self.manifest.entry](inputs)


def load(
    directory: str | Path, *, platform: str | None = None, check_golden: bool = True
) -> Artifact:
    """Validate and load an artifact folder (see the module docstring for what is checked).

    Args:
      platform: where to run ("cpu", "cuda"); default the current jax backend.
      check_golden: re-run the golden pairs (leave on; off only to inspect a broken artifact).
    """
    root = Path(directory)
    mpath = root / MANIFEST_FILE
    if not mpath.is_file():
        raise ArtifactError(str(mpath), "<file>", "missing")
    manifest = from_json(mpath.read_text(), str(mpath))
    platform = platform or export.default_export_platform()
    _check_build(manifest.build, str(mpath), platform)
    for name, digest in manifest.files.items():
        path = root / name
        if not path.is_file():
            raise ArtifactError(str(path), f"files.{name}", "missing")
        if sha256(path) != digest:
            raise ArtifactError(str(path), f"files.{name}", "sha256 mismatch (file changed)")
    functions = {}
    for fname, spec in manifest.functions.items():
        exp = _load_blob(root / spec.blob, manifest.build)
        _check_signature(spec, exp, str(mpath), fname)
        params = load_file(str(root / spec.weights))
        _check_params(spec, params, str(root / spec.weights))
        fn = Function(fname, spec, exp, params, _device(platform))
        if check_golden:
            gold = np.load(root / spec.golden)
            g_in = {k[3:]: gold[k] for k in gold.files if k.startswith("in/")}
            g_out = {k[4:]: gold[k] for k in gold.files if k.startswith("out/")}
            check_inputs(spec, g_in, str(root / spec.golden))
            _check_golden(
                fn, g_in, g_out, spec.golden_atol, spec.golden_rtol, str(root / spec.golden)
            )
        functions[fname] = fn
    return Artifact(root, manifest, functions)


def _check_build(b: BuildInfo, file: str, platform: str) -> None:
    lo, hi = b.jax_window
    if not version_tuple(lo) <= version_tuple(jax.__version__) < version_tuple(hi):
        raise ArtifactError(
            file, "build.jax_window", f"running jax {jax.__version__} is outside [{lo}, {hi})"
        )
    cc_lo = export.minimum_supported_calling_convention_version
    cc_hi = export.maximum_supported_calling_convention_version
    if not cc_lo <= b.calling_convention_version <= cc_hi:
        raise ArtifactError(
            file,
            "build.calling_convention_version",
            f"{b.calling_convention_version} outside this jax's [{cc_lo}, {cc_hi}]",
        )
    if platform not in b.platforms:
        raise ArtifactError(
            file, "build.platforms", f"{platform!r} was not exported ({b.platforms})"
        )


def _load_blob(path: Path, build: BuildInfo) -> export.Exported:
    try:
        exp = export.deserialize(bytearray(path.read_bytes()))
    except Exception as e:  # flatbuffers raises assorted errors on garbage
        raise ArtifactError(
            str(path), "<blob>", f"not a jax.export blob ({type(e).__name__}: {e})"
        ) from None
    if tuple(exp.platforms) != tuple(build.platforms):
        raise ArtifactError(
            str(path), "build.platforms", f"blob has {exp.platforms}, manifest {build.platforms}"
        )
    return exp


def _check_signature(spec: FunctionSpec, exp: export.Exported, file: str, fname: str) -> None:
    try:
        params, inputs, outputs = _signature(exp)
    except ValueError as e:
        raise ArtifactError(spec.blob, "<blob>", f"not the exporter ABI: {e}") from None
    for role, declared, actual in (
        ("params", spec.params, params),
        ("inputs", spec.inputs, inputs),
        ("outputs", spec.outputs, outputs),
    ):
        have = {t.name: t for t in _specs(actual)}
        for t in declared:
            field = f"functions.{fname}.{role}.{t.name}"
            if t.name not in have:
                raise ArtifactError(file, field, "not in the blob")
            if have[t.name] != t:
                h = have[t.name]
                raise ArtifactError(
                    file, field, f"manifest {t.dtype}{list(t.shape)}, blob {h.dtype}{list(h.shape)}"
                )
        if len(have) != len(declared):
            extra = sorted(set(have) - {t.name for t in declared})
            raise ArtifactError(file, f"functions.{fname}.{role}", f"blob also has {extra}")


def _check_params(spec: FunctionSpec, params: Arrays, file: str) -> None:
    for t in spec.params:
        if t.name not in params:
            raise ArtifactError(file, t.name, "missing tensor")
        x = params[t.name]
        if tuple(x.shape) != t.shape or str(x.dtype) != t.dtype:
            raise ArtifactError(
                file, t.name, f"expected {t.dtype}{list(t.shape)}, got {x.dtype}{list(x.shape)}"
            )
