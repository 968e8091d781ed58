"""Conversion rules: "this upstream key, transformed, goes to this params path", and applying them.

Applying a list of `Rule`s records which upstream keys were used; a checkpoint with keys the rules
need but it lacks (missing), keys no rule uses (unexpected) or arrays of the wrong shape raises
`CheckpointMismatchError`, naming them. Torch layouts become Flax layouts by `linear_t`, `conv_t`,
LayerNorm `weight -> scale`, and `fused_chunk` for fused `in_proj` / `qkv` weights.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

StateDict = Mapping[str, np.ndarray]
Transform = Callable[[np.ndarray], np.ndarray]


class CheckpointMismatchError(ValueError):
    """A checkpoint does not match the expected layout or model size."""


def identity(x: np.ndarray) -> np.ndarray:
    return x


def linear_t(x: np.ndarray) -> np.ndarray:
    """torch Linear weight (out, in) -> Flax Dense kernel (in, out)."""
    return np.ascontiguousarray(x.T)


def conv_t(x: np.ndarray) -> np.ndarray:
    """torch Conv2d weight (O, I, kh, kw) -> Flax Conv kernel (kh, kw, I, O)."""
    return np.ascontiguousarray(x.transpose(2, 3, 1, 0))


def fused_chunk(i: int, n: int = 3, then: Transform = identity) -> Transform:
    """Row chunk `i` of `n` (fused q/k/v along dim 0), then `then`."""

    def f(x: np.ndarray) -> np.ndarray:
        if x.shape[0] % n:
            raise CheckpointMismatchError(
                f"fused tensor of shape {x.shape} is not divisible by {n}"
            )
        size = x.shape[0] // n
        return then(x[i * size : (i + 1) * size])

    return f


def squeeze_leading(x: np.ndarray) -> np.ndarray:
    """(1, 1, C) / (1, N, C) class tokens and positional embeddings -> drop leading 1s."""
    while x.ndim > 1 and x.shape[0] == 1:
        x = x[0]
    return x


@dataclasses.dataclass(frozen=True)
class Rule:
    """Upstream key `src`, transformed by `fn`, is stored at params path `dst`."""

    src: str
    dst: tuple[str, ...]
    fn: Transform = identity


def _set(tree: dict[str, Any], path: tuple[str, ...], value: np.ndarray) -> None:
    for name in path[:-1]:
        tree = tree.setdefault(name, {})
    tree[path[-1]] = value


def _natural(key: str) -> list[Any]:
    """Sort key that orders `layers.2` before `layers.10`."""
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", key)]


def _fmt(keys: Iterable[str], limit: int = 20) -> str:
    keys = sorted(keys, key=_natural)
    head = ", ".join(keys[:limit])
    return head + (f", ... ({len(keys) - limit} more)" if len(keys) > limit else "")


def apply_rules(
    sd: StateDict, rules: Iterable[Rule], ignore: Iterable[str] = (), layout: str = ""
) -> dict[str, Any]:
    """Builds a params tree from a state dict by rules, failing loudly on any mismatch.

    Args:
      sd: upstream state dict (numpy arrays).
      rules: conversion rules.
      ignore: regexes (full match) of upstream keys that carry no weights (buffers, ids).
      layout: name used in error messages.

    Returns:
      Nested dict of float32 numpy arrays.

    Raises:
      CheckpointMismatchError: naming missing and unexpected keys.
    """
    out: dict[str, Any] = {}
    used: set[str] = set()
    missing: list[str] = []
    for rule in rules:
        if rule.src not in sd:
            missing.append(rule.src)
            continue
        used.add(rule.src)
        _set(out, rule.dst, np.asarray(rule.fn(np.asarray(sd[rule.src])), dtype=np.float32))
    ignore_re = [re.compile(p) for p in ignore]
    unexpected = [k for k in sd if k not in used and not any(p.fullmatch(k) for p in ignore_re)]
    if missing or unexpected:
        parts = [f"checkpoint does not match layout {layout!r}"]
        if missing:
            parts.append(f"missing keys ({len(missing)}): {_fmt(missing)}")
        if unexpected:
            parts.append(f"unexpected keys ({len(unexpected)}): {_fmt(unexpected)}")
        raise CheckpointMismatchError("; ".join(parts))
    return out


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dict -> {"a/b/c": leaf}."""
    flat: dict[str, Any] = {}
    for k, v in tree.items():
        path = f"{prefix}{k}"
        if isinstance(v, Mapping):
            flat.update(flatten(v, path + "/"))
        else:
            flat[path] = v
    return flat


def validate_shapes(params: Mapping[str, Any], expected: Mapping[str, Any], what: str = "") -> None:
    """Checks a converted tree has exactly the expected paths and shapes.

    Args:
      params: converted params (nested dict of arrays).
      expected: nested dict of arrays or `jax.ShapeDtypeStruct`s (e.g. `jax.eval_shape(init)`).
      what: model name for the error message.

    Raises:
      CheckpointMismatchError: naming missing / unexpected params and shape mismatches, with the
        hint that the config variant may not match the checkpoint.
    """
    got, want = flatten(params), flatten(expected)
    missing = sorted(set(want) - set(got))
    unexpected = sorted(set(got) - set(want))
    bad = [
        f"{k}: checkpoint {tuple(np.shape(got[k]))} vs model {tuple(want[k].shape)}"
        for k in sorted(set(got) & set(want))
        if tuple(np.shape(got[k])) != tuple(want[k].shape)
    ]
    if missing or unexpected or bad:
        parts = [f"converted weights do not fit {what or 'the model'} (is the variant right?)"]
        if missing:
            parts.append(f"missing params ({len(missing)}): {_fmt(missing)}")
        if unexpected:
            parts.append(f"unexpected params ({len(unexpected)}): {_fmt(unexpected)}")
        if bad:
            parts.append(f"shape mismatches ({len(bad)}): {_fmt(bad, 10)}")
        raise CheckpointMismatchError("; ".join(parts))


def layernorm_rules(src: str, dst: tuple[str, ...]) -> list[Rule]:
    return [Rule(f"{src}.weight", (*dst, "scale")), Rule(f"{src}.bias", (*dst, "bias"))]


def dense_rules(src: str, dst: tuple[str, ...]) -> list[Rule]:
    return [Rule(f"{src}.weight", (*dst, "kernel"), linear_t), Rule(f"{src}.bias", (*dst, "bias"))]
