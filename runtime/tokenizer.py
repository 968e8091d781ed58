"""CLIP's byte-level BPE tokenizer for deploy: the same token ids as `skills.encoders.tokenizer`,
from the merges file a skill artifact carries (`VOCAB_FILE`), with the standard library only.

The runtime cannot import skills (imports point envs <- runtime <- ... <- skills) nor need the
`regex` package, so CLIP's pre-tokenizer regex
`<|startoftext|>|<|endoftext|>|'s|'t|'re|'ve|'m|'ll|'d|[\\p{L}]+|[\\p{N}]|[^\\s\\p{L}\\p{N}]+`
is a scanner over `unicodedata` categories that tries the same alternatives in the same order at
each position (leftmost, first alternative wins, each greedy). Text cleaning is CLIP's without
ftfy (HTML unescape twice, whitespace collapse, lower case), which is what the skills' tokenizer
does where ftfy is not installed; ftfy only changes mojibake, never plain object words.
"""

from __future__ import annotations

import functools
import gzip
import html
import os
import unicodedata
from collections.abc import Sequence
from pathlib import Path

import numpy as np

VOCAB_FILE = "clip_bpe_vocab.txt.gz"  # the merges file inside a skill artifact
SOT, EOT = "<|startoftext|>", "<|endoftext|>"
NUM_MERGES = 49152 - 256 - 2  # 48894 merges give CLIP's 49408-token vocabulary
_SPECIALS = (SOT, EOT)
_CONTRACTIONS = ("'s", "'t", "'re", "'ve", "'m", "'ll", "'d")


@functools.lru_cache
def bytes_to_unicode() -> dict[int, str]:
    """GPT-2's reversible map from the 256 byte values to printable unicode characters."""
    printable = [
        *range(ord("!"), ord("~") + 1),
        *range(ord("¡"), ord("¬") + 1),
        *range(ord("®"), ord("ÿ") + 1),
    ]
    others = [b for b in range(256) if b not in printable]
    codes = printable + [256 + i for i in range(len(others))]
    return {b: chr(c) for b, c in zip(printable + others, codes, strict=True)}


def clean_text(text: str) -> str:
    """CLIP's cleaning without ftfy: HTML unescape (twice), collapse whitespace, lower case."""
    text = html.unescape(html.unescape(text)).strip()
    return " ".join(text.split()).lower()


def _kind(ch: str) -> str:
    """'L' letter, 'N' number, 's' whitespace, 'o' anything else (the regex's classes)."""
    if ch.isspace():
        return "s"
    cat = unicodedata.category(ch)[0]
    return cat if cat in "LN" else "o"


def pre_tokenize(text: str) -> list[str]:
    """The pieces `regex.findall` of CLIP's pattern (IGNORECASE) yields on cleaned `text`."""
    pieces, i, n = [], 0, len(text)
    while i < n:  # cleaned text is lower case, so IGNORECASE needs no folding here
        head = next((s for s in _SPECIALS + _CONTRACTIONS if text.startswith(s, i)), None)
        if head is not None:
            pieces.append(text[i : i + len(head)])
            i += len(head)
            continue
        kind = _kind(text[i])
        if kind == "s":
            i += 1
            continue
        j = i + 1
        if kind != "N":  # letters and "other" runs are greedy; a number is one character
            while j < n and _kind(text[j]) == kind:
                j += 1
        pieces.append(text[i:j])
        i = j
    return pieces


class ClipTokenizer:
    """Tokenizer over a CLIP merges file: `tokenizer(texts) -> (N, context_length) int32`.

    Rows are `[SOT, ids..., EOT, 0, ...]`; over-long texts are truncated with EOT last.
    """

    def __init__(self, merges_path: str | os.PathLike, context_length: int = 77):
        path = Path(merges_path)
        if not path.is_file():
            raise FileNotFoundError(f"CLIP BPE merges file not found: {path}")
        if context_length < 2:
            raise ValueError(f"context_length must be >= 2, got {context_length}")
        lines = gzip.open(path).read().decode("utf-8").split("\n")
        merges = [tuple(line.split()) for line in lines[1 : NUM_MERGES + 1]]
        if len(merges) != NUM_MERGES or any(len(m) != 2 for m in merges):
            raise ValueError(f"{path} is not a CLIP BPE merges file ({len(merges)} merges)")
        chars = list(bytes_to_unicode().values())
        vocab = chars + [c + "</w>" for c in chars] + ["".join(m) for m in merges] + [SOT, EOT]
        self.ids = {tok: i for i, tok in enumerate(vocab)}
        self.ranks = {m: i for i, m in enumerate(merges)}
        self.byte_map = bytes_to_unicode()
        self.sot_id, self.eot_id = self.ids[SOT], self.ids[EOT]
        self.context_length = context_length
        self._cache: dict[str, list[str]] = {SOT: [SOT], EOT: [EOT]}

    def _bpe(self, token: str) -> list[str]:
        """Merge one byte-mapped pre-token by rank, lowest-ranked adjacent pair first."""
        if token in self._cache:
            return self._cache[token]
        word = [*token[:-1], token[-1] + "</w>"]
        while len(word) > 1:
            pairs = set(zip(word, word[1:], strict=False))
            best = min(pairs, key=lambda p: self.ranks.get(p, NUM_MERGES))
            if best not in self.ranks:
                break
            merged, i = [], 0
            while i < len(word):
                if word[i : i + 2] == list(best):
                    merged.append(word[i] + word[i + 1])
                    i += 2
                else:
                    merged.append(word[i])
                    i += 1
            word = merged
        self._cache[token] = word
        return word

    def encode(self, text: str) -> list[int]:
        """Token ids of `text` without SOT/EOT."""
        out: list[int] = []
        for piece in pre_tokenize(clean_text(text)):
            mapped = "".join(self.byte_map[b] for b in piece.encode("utf-8"))
            out.extend(self.ids[t] for t in self._bpe(mapped))
        return out

    def __call__(self, texts: str | Sequence[str]) -> np.ndarray:
        texts = [texts] if isinstance(texts, str) else list(texts)
        if not texts:
            raise ValueError("tokenize needs at least one text")
        rows = np.zeros((len(texts), self.context_length), np.int32)
        for r, text in enumerate(texts):
            if not isinstance(text, str):
                raise TypeError(f"texts[{r}] is {type(text).__name__}, expected str")
            ids = [self.sot_id, *self.encode(text)][: self.context_length - 1] + [self.eot_id]
            rows[r, : len(ids)] = ids
        return rows
