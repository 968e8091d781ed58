"""Merge the eval.json shards of one closed-loop evaluation into one eval.json.

    python -m skills.eval.merge OUT_DIR SHARD_DIR/eval.json [SHARD_DIR/eval.json ...]

A machine with many cores evaluates a skill faster as several `eval_skill.py` processes over
disjoint seed ranges (`--seed S --episodes N` each); this joins their per-episode records, checks
they evaluated the same policy the same way, and recomputes every split's numbers from the joined
episodes (`skills.eval.stats.summarize`: the Wilson interval of the whole set, not an average of
the shards'). Writes `OUT_DIR/eval.json` and `OUT_DIR/EVAL.md` (temp file + rename).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from skills.eval.resummarize import episode_from_json
from skills.eval.stats import markdown_table, summarize

# Fields that must agree between shards: the same run evaluated the same way.
SAME = ("run", "task", "controller", "arm_residual_gain", "image_size", "policy_hz", "chunking")


def merge_evals(docs: Sequence[dict[str, Any]], names: Sequence[str]) -> dict[str, Any]:
    """One eval document from shards (`names` label them in errors)."""
    if not docs:
        raise ValueError("merge_evals needs at least one shard")
    if len(names) != len(docs):
        raise ValueError(f"{len(docs)} shards but {len(names)} names")
    for doc, name in zip(docs, names, strict=True):
        if "episodes" not in doc or "splits" not in doc:
            raise ValueError(f"{name}: no 'episodes' / 'splits' (not an eval_skill.py eval.json)")
    first = docs[0]
    for doc, name in zip(docs[1:], names[1:], strict=True):
        for field in SAME:
            if doc.get(field) != first.get(field):
                raise ValueError(
                    f"{name}: field {field!r} is {doc.get(field)!r}, but {names[0]} has "
                    f"{first.get(field)!r}; shards must evaluate the same run the same way"
                )
    rows: dict[str, list[dict[str, Any]]] = {}
    owner: dict[tuple[str, int], str] = {}
    for doc, name in zip(docs, names, strict=True):
        for split, eps in doc["episodes"].items():
            for ep in eps:
                key = (split, int(ep["seed"]))
                if key in owner:
                    raise ValueError(
                        f"{name}: split {split!r} seed {key[1]} is also in {owner[key]}; "
                        "shards must cover disjoint seeds"
                    )
                owner[key] = name
                rows.setdefault(split, []).append(ep)
    merged = {k: first[k] for k in SAME if k in first}
    merged["episodes"] = {s: sorted(r, key=lambda e: int(e["seed"])) for s, r in rows.items()}
    merged["splits"] = {
        s: summarize([episode_from_json(e) for e in r]) for s, r in merged["episodes"].items()
    }
    for eps in merged["episodes"].values():  # today's verdicts, as resummarize writes them
        for row in eps:
            e = episode_from_json(row)
            row["end_reason"], row["success"] = e.end_reason, e.success
    merged["wall_s"] = max(float(d.get("wall_s", 0.0)) for d in docs)  # the shards ran at once
    merged["shards"] = list(names)
    return merged


def write_merged(out_dir: Path | str, shard_paths: Sequence[Path | str]) -> dict[str, Any]:
    """Merge the shard files into `out_dir/eval.json` and `EVAL.md`; returns the document."""
    paths = [Path(p) for p in shard_paths]
    docs = []
    for p in paths:
        try:
            docs.append(json.loads(p.read_text()))
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"{p}: cannot read an eval.json ({err})") from err
    merged = merge_evals(docs, [str(p) for p in paths])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = max(len(e) for e in merged["episodes"].values())
    title = f"{merged['task']}: {Path(merged['run']).name} closed loop ({n} episodes per split)"
    for name, text in (
        ("eval.json", json.dumps(merged, indent=1)),
        ("EVAL.md", markdown_table(merged["splits"], title)),
    ):
        tmp = out / f".{name}.tmp"
        tmp.write_text(text)
        tmp.replace(out / name)
    return merged


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    if len(args) < 2:
        raise SystemExit("usage: python -m skills.eval.merge OUT_DIR SHARD/eval.json [...]")
    merged = write_merged(args[0], args[1:])
    for split, s in merged["splits"].items():
        print(f"{merged['task']} {split}: {s['successes']}/{s['episodes']} "
              f"(95% CI {s['success_ci95'][0]:.2f}-{s['success_ci95'][1]:.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
