"""CLIP's byte-level BPE tokenizer (vocabulary of 49408, context 77, SOT/EOT tokens) for training.

The algorithm is `runtime.tokenizer`'s (deploy tokenizes the planner's words without the skills
package, and one implementation keeps training and deploy on the same ids). This adds what
training and the weight converters need on top: the shipped merges file
`assets/bpe_simple_vocab_16e6.txt.gz` (OpenAI's, MIT licence, see `assets/NOTICE`), ftfy's
mojibake repair when ftfy is installed (plain object words tokenize the same without it),
`decode`, and the vocabulary views (`encoder`, `merges`) that `transformers.CLIPTokenizer` is
built from in the parity tests.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from pathlib import Path

from runtime import tokenizer as deploy_tokenizer

DEFAULT_BPE_PATH = Path(__file__).parent / "assets" / "bpe_simple_vocab_16e6.txt.gz"
SOT, EOT = deploy_tokenizer.SOT, deploy_tokenizer.EOT


def _fix_mojibake(text: str) -> str:
    try:
        import ftfy
    except ImportError:
        return text
    return ftfy.fix_text(text)


class ClipTokenizer(deploy_tokenizer.ClipTokenizer):
    """CLIP BPE tokenizer over the shipped merges file (or `bpe_path`).

    Attributes (besides the deploy tokenizer's `ids`, `ranks`, `sot_id`, `eot_id`,
    `context_length`):
      encoder: token string -> id (the same dict as `ids`).
      decoder: id -> token string.
    """

    def __init__(self, bpe_path: str | os.PathLike | None = None, context_length: int = 77) -> None:
        super().__init__(DEFAULT_BPE_PATH if bpe_path is None else bpe_path, context_length)
        self.encoder = self.ids
        self.decoder = {i: tok for tok, i in self.ids.items()}
        self._byte_decoder = {c: b for b, c in self.byte_map.items()}

    @property
    def vocab_size(self) -> int:
        return len(self.ids)

    @property
    def merges(self) -> list[tuple[str, str]]:
        """The merges in rank order."""
        return sorted(self.ranks, key=self.ranks.__getitem__)

    def encode(self, text: str) -> list[int]:
        """Token ids of `text` without SOT/EOT."""
        return super().encode(_fix_mojibake(text))

    def decode(self, ids: Sequence[int]) -> str:
        """Inverse of `encode` up to cleaning (special tokens are kept as text)."""
        text = "".join(self.decoder[int(i)] for i in ids)
        # "</w>" is made of printable ASCII, so it survives the byte map and marks word ends.
        raw = bytearray(self._byte_decoder[c] for c in text)
        return raw.decode("utf-8", errors="replace").replace("</w>", " ").strip()


@functools.lru_cache(maxsize=4)
def default_tokenizer(context_length: int = 77) -> ClipTokenizer:
    """The shipped CLIP tokenizer, built once per process."""
    return ClipTokenizer(context_length=context_length)
