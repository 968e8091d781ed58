"""runtime.tokenizer gives the skills' CLIP tokenizer's ids (the artifact's text function was
trained on those), on the scenes' object names, the repo's prose and random unicode strings."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import regex

from runtime.tokenizer import ClipTokenizer, pre_tokenize
from skills.encoders.tokenizer import DEFAULT_BPE_PATH, default_tokenizer

ROOT = Path(__file__).resolve().parents[2]

# CLIP's own pre-tokenizer (OpenAI `simple_tokenizer.py`), the reference for the deploy scanner.
_PATTERN = regex.compile(
    r"""<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+""",
    regex.IGNORECASE,
)


def _graph_words(path: Path) -> set[str]:
    """Every object, node name and description of a scene-graph JSON file."""
    g = json.loads(path.read_text())
    words = {n["name"] for n in g["nodes"]} | {n["description"] for n in g["nodes"]}
    for w in g["waypoints"]:
        words |= set(w["objects"]) | {w["description"]}
    return {w for w in words if w}


def _scene_words() -> list[str]:
    graphs = [
        ROOT / "envs/scenes/house_graph.json",
        *sorted(ROOT.glob("skills/planner/sample_graphs/*.json")),
    ]
    words = set().union(*(_graph_words(p) for p in graphs))
    assert {"soda can"} <= words and len(words) > 20
    return sorted(words)


def _prose_words() -> list[str]:
    text = " ".join(
        p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    )
    words = sorted(set(text.split()))
    assert len(words) > 1000
    return words


EDGE_CASES = [
    "a photo of a cat.",
    "Pick up the RED cup!",
    "it's 3.14 o'clock, isn't it? WE'LL see; she'D",
    "!'s ''s 's'",
    "naïve café — ünïcödé 東京 ½ ² Ⅻ ٣",
    "  many   spaces\tand\nnewlines ",
    "&amp;lt;tag&amp;gt; &quot;quoted&quot;",
    "<|startoftext|>hello<|endoftext|> <|STARTOFTEXT|>",
    "x" * 300,
    "",
]


@pytest.fixture(scope="module")
def tokenizers():
    return ClipTokenizer(DEFAULT_BPE_PATH), default_tokenizer()


@pytest.mark.parametrize("source", ["scenes", "prose", "edge"])
def test_same_ids_as_skills_tokenizer(tokenizers, source):
    ours, theirs = tokenizers
    texts = {"scenes": _scene_words, "prose": _prose_words, "edge": lambda: EDGE_CASES}[source]()
    np.testing.assert_array_equal(ours(texts), theirs(texts))


def test_same_ids_on_random_unicode(tokenizers):
    ours, theirs = tokenizers
    alphabet = list("abcXYZ019 '.,!?-_<|>&;\t") + [
        "é",
        "ß",
        "東",
        "٣",
        "½",
        "Ⅻ",
        "\u0301",
        "😀",
        "\u00a0",
    ]
    rng = np.random.default_rng(0)
    texts = ["".join(rng.choice(alphabet, size=rng.integers(1, 30))) for _ in range(400)]
    np.testing.assert_array_equal(ours(texts), theirs(texts))


def test_pre_tokenizer_is_clip_regex():
    for text in EDGE_CASES + ["don't 12ab 'll'd", "a1b2 !!x"]:
        cleaned = " ".join(text.split()).lower()
        assert pre_tokenize(cleaned) == _PATTERN.findall(cleaned), text


def test_layout_and_errors(tmp_path):
    tok = ClipTokenizer(DEFAULT_BPE_PATH, context_length=8)
    ids = tok(["a photo of a cat.", "x" * 50])
    assert ids.dtype == np.int32 and ids.shape == (2, 8)
    assert ids[0].tolist() == [49406, 320, 1125, 539, 320, 2368, 269, 49407]
    assert ids[1, 0] == 49406 and ids[1, -1] == 49407
    with pytest.raises(FileNotFoundError, match="merges file not found"):
        ClipTokenizer(tmp_path / "none.txt.gz")
    bad = tmp_path / "bad.txt.gz"
    import gzip

    bad.write_bytes(gzip.compress(b"#version\na b\n"))
    with pytest.raises(ValueError, match="not a CLIP BPE merges file"):
        ClipTokenizer(bad)
    with pytest.raises(ValueError, match="at least one"):
        tok([])
    with pytest.raises(TypeError, match="expected str"):
        tok(["ok", 3])  # type: ignore[list-item]
