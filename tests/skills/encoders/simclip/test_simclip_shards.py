"""Corpus renders and shards: round trip, masks on the object's pixels, loud failures."""

import zipfile
from pathlib import Path

import numpy as np
import pytest

from skills.encoders.simclip import shards, vocab
from skills.encoders.simclip.corpus import ALL_NAMES, CorpusConfig, generate

CFG = CorpusConfig(image_size=64, max_objects=3, max_slots=4, samples_per_template=6)


@pytest.fixture(scope="module")
def samples():
    return list(generate(5, 12, CFG))


def test_shards_round_trip(samples, tmp_path):
    paths = shards.write_corpus(tmp_path, samples, shard_size=5)
    assert [p.name for p in paths] == ["shard-00000.npz", "shard-00001.npz", "shard-00002.npz"]
    d = shards.read_corpus(tmp_path)
    assert d["images"].shape == (12, 64, 64, 3)
    for i, s in enumerate(samples):
        np.testing.assert_array_equal(d["images"][i], s.image)
        np.testing.assert_array_equal(d["labels"][i], s.labels)
        np.testing.assert_array_equal(d["name_id"][i], s.name_id)
        assert tuple(d["captions"][i]) == s.captions
        assert d["cameras"][i] == s.camera


def test_masks_sit_on_the_objects_pixels(samples):
    # A mask aligned to its object is coloured like it: the dominant channel inside the mask of
    # a red / green / blue object is its channel. A shifted or swapped mask lands elsewhere.
    channel = {"red": 0, "green": 1, "blue": 2}
    checked = agree = 0
    for s in samples:
        for k, (name, color) in enumerate(zip(s.name_id, s.color_id, strict=True)):
            if name < 0 or name >= len(vocab.KIND_NAMES):
                continue
            cname = vocab.COLOR_NAMES[color]
            if cname not in channel:
                continue
            mean = s.image[s.labels == k + 1].astype(float).mean(0)
            checked += 1
            agree += int(np.argmax(mean) == channel[cname])
    assert checked >= 3
    assert agree / checked >= 0.8


def test_captions_name_their_slot_and_no_held_out_pair_in_train(samples):
    for s in samples:
        assert s.name_id[0] >= 0 and s.captions[0]
        for name, color, named, cap in zip(
            s.name_id, s.color_id, s.named_color, s.captions, strict=True
        ):
            if name < 0:
                assert cap == ""
                continue
            assert ALL_NAMES[name] in cap
            if named:
                assert vocab.COLOR_NAMES[color] in cap
            if name < len(vocab.KIND_NAMES):
                assert not vocab.is_held_out(vocab.COLOR_NAMES[color], ALL_NAMES[name])


def test_heldout_split_leads_with_a_held_out_pair():
    cfg = CorpusConfig(image_size=64, max_objects=2, max_slots=3, split="heldout")
    for s in generate(1, 4, cfg):
        name, color = ALL_NAMES[s.name_id[0]], vocab.COLOR_NAMES[s.color_id[0]]
        assert vocab.is_held_out(color, name) and s.named_color[0]


def test_truncated_shard_names_the_file(samples, tmp_path):
    path = shards.write_shard(tmp_path / "shard-00000.npz", samples[:4])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(shards.ShardError, match="shard-00000.npz") as err:
        shards.read_corpus(tmp_path)
    assert err.value.path == path


def _rewrite(path: Path, **changes):
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    d.update(changes)
    np.savez(path, **d)


def test_malformed_sample_names_file_and_index(samples, tmp_path):
    path = shards.write_shard(tmp_path / "shard-00003.npz", samples[:4])
    with np.load(path) as z:
        labels = z["labels"].copy()
    labels[2, 0, 0] = 200  # a slot that does not exist, in sample 2
    _rewrite(path, labels=labels)
    with pytest.raises(shards.ShardError, match=r"shard-00003.npz \[sample 2\]") as err:
        shards.read_shard(path)
    assert err.value.index == 2


def test_short_array_names_the_first_missing_index(samples, tmp_path):
    path = shards.write_shard(tmp_path / "shard-00001.npz", samples[:4])
    with np.load(path) as z:
        tokens = z["tokens"][:3]
    _rewrite(path, tokens=tokens)
    with pytest.raises(shards.ShardError, match=r"\[sample 3\].*tokens holds 3 samples"):
        shards.read_shard(path)


def test_missing_eot_names_the_sample(samples, tmp_path):
    path = shards.write_shard(tmp_path / "shard-00002.npz", samples[:4])
    with np.load(path) as z:
        tokens = z["tokens"].copy()
    tokens[1, 0, :] = np.where(tokens[1, 0] > 0, 400, 0)  # no end-of-text token left
    _rewrite(path, tokens=tokens)
    with pytest.raises(shards.ShardError, match=r"\[sample 1\].*end-of-text"):
        shards.read_shard(path)


def test_not_a_zip_is_reported(tmp_path):
    path = tmp_path / "shard-00000.npz"
    path.write_bytes(b"not a shard")
    with pytest.raises(shards.ShardError, match="unreadable or truncated"):
        shards.read_shard(path)
    assert not zipfile.is_zipfile(path)
