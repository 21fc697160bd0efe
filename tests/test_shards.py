"""Shard format: round trip, byte determinism, crash safety and corruption detection."""
import json
import pickle

import numpy as np
import pytest

from unimate_jax import motion, names
from unimate_jax.data import zoo
from unimate_jax.data.shards import MANIFEST, ClipRecord, ShardedDataset, ShardError, write_shards


@pytest.fixture(scope="module")
def records():
    """Five records on three different rigs with real canonical features."""
    out = []
    for k, (family, m) in enumerate([("biped", "walk"), ("snake", "slither"), ("robot_arm", "rotate_base"),
                                     ("biped", "jump"), ("fish", "swim")]):
        rig = zoo.make_rig(family, np.random.default_rng(k))
        clip = zoo.make_clip(rig, m, np.random.default_rng(100 + k), frames=6 + k)
        raw = list(rig.skeleton.names)
        std = names.standardize(raw)
        facing = names.facing_pair(std, raw)
        can = motion.canonicalize(clip.animation, facing)
        feats = motion.encode(can.animation, facing, canonical=False).astype(np.float32)
        out.append(ClipRecord(f"zoo/{family}/{m}_{k}", "zoo", family, can.animation.skeleton, tuple(std),
                              facing, feats, clip.captions))
    return out


def _assert_same(a: ClipRecord, b: ClipRecord):
    assert (a.clip_id, a.source, a.skeleton_type, a.captions, a.standard_names) == \
        (b.clip_id, b.source, b.skeleton_type, b.captions, b.standard_names)
    assert a.facing == b.facing
    np.testing.assert_array_equal(a.features, b.features)
    assert a.features.dtype == b.features.dtype == np.float32
    np.testing.assert_array_equal(a.skeleton.parents, b.skeleton.parents)
    np.testing.assert_array_equal(a.skeleton.offsets, b.skeleton.offsets)
    assert a.skeleton.names == b.skeleton.names and a.skeleton.end_sites == b.skeleton.end_sites
    assert a.skeleton.key == b.skeleton.key


def test_round_trip_across_shards(tmp_path, records):
    manifest = write_shards(records, tmp_path, clips_per_shard=2, config_hash="abc")
    assert manifest["num_shards"] == 3 and [s["num_clips"] for s in manifest["shards"]] == [2, 2, 1]
    assert manifest["num_clips"] == 5 and manifest["num_frames"] == sum(r.num_frames for r in records)
    assert manifest["skeleton_types"] == {"biped": 2, "fish": 1, "robot_arm": 1, "snake": 1}
    ds = ShardedDataset(tmp_path, cache_shards=1)
    assert len(ds) == 5
    for i in (0, 3, 1, 4, 2, -1):  # random access across shards with a one-shard cache
        _assert_same(ds[i], records[i])
    with pytest.raises(IndexError):
        ds[5]
    assert ds.skeleton_types == tuple(r.skeleton_type for r in records)
    np.testing.assert_array_equal(ds.num_joints, [r.num_joints for r in records])
    expected = motion.FeatureStats.compute(r.features for r in records)
    np.testing.assert_allclose(ds.stats.root_mean, expected.root_mean)
    np.testing.assert_allclose(ds.stats.joint_std, expected.joint_std)
    # Picklable for grain worker processes (the cache is not carried).
    clone = pickle.loads(pickle.dumps(ds))
    _assert_same(clone[2], records[2])


def test_rewrite_is_byte_identical_and_removes_stale_shards(tmp_path, records):
    write_shards(records, tmp_path / "a", clips_per_shard=2)
    write_shards(iter(records), tmp_path / "b", clips_per_shard=2)  # streamed input, same bytes
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files == ["manifest.json", "shard-00000.npz", "shard-00001.npz", "shard-00002.npz", "stats.json"]
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    write_shards(records[:2], tmp_path / "a", clips_per_shard=2)
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["manifest.json", "shard-00000.npz", "stats.json"]
    assert len(ShardedDataset(tmp_path / "a")) == 2


def test_interrupted_write_leaves_nothing_a_reader_accepts(tmp_path, records):
    write_shards(records, tmp_path, clips_per_shard=2)  # an older complete dataset in the same folder

    def crashing():
        for k, r in enumerate(records):
            if k == 3:  # the first shard of the new run is already in place
                raise RuntimeError("killed")
            yield r

    with pytest.raises(RuntimeError, match="killed"):
        write_shards(crashing(), tmp_path, clips_per_shard=2)
    assert not (tmp_path / MANIFEST).exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no half-written temp files
    with pytest.raises(ShardError, match="no manifest.json"):
        ShardedDataset(tmp_path)


def test_corrupt_or_missing_shards_are_refused(tmp_path, records):
    write_shards(records, tmp_path, clips_per_shard=2)
    shard = tmp_path / "shard-00001.npz"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    ds = ShardedDataset(tmp_path)
    _assert_same(ds[0], records[0])  # other shards still read
    with pytest.raises(ShardError, match="checksum"):
        ds[2]
    shard.unlink()
    with pytest.raises(ShardError, match="missing"):
        ShardedDataset(tmp_path)
    m = json.loads((tmp_path / MANIFEST).read_text())
    m["version"] = 99
    (tmp_path / MANIFEST).write_text(json.dumps(m))
    with pytest.raises(ShardError, match="unsupported dataset format"):
        ShardedDataset(tmp_path)


def test_bad_records_raise(tmp_path, records):
    r = records[0]
    bad = ClipRecord(r.clip_id, r.source, r.skeleton_type, r.skeleton, r.standard_names, r.facing,
                     r.features[:, :-1], r.captions)
    with pytest.raises(ShardError, match="features have shape"):
        write_shards([bad], tmp_path)
    with pytest.raises(ShardError, match="duplicate clip_id"):
        write_shards([r, r], tmp_path)
    with pytest.raises(ShardError, match="no clips"):
        write_shards([], tmp_path)
