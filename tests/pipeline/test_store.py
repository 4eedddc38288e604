"""Artifact store: atomic writes, chunking, manifests and freshness."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from pipeline import store


def test_zarr_round_trip_chunks_per_frame(tmp_path: Path):
    depth = np.random.default_rng(0).random((2, 5, 16, 20)).astype(np.float32)
    poses = np.tile(np.eye(4), (5, 1, 1))
    store.write_zarr(tmp_path / "a.zarr", {"depth": depth, "poses": poses}, attrs={"k": 1})
    arrays, attrs = store.read_zarr(tmp_path / "a.zarr")
    np.testing.assert_array_equal(arrays["depth"], depth)
    np.testing.assert_array_equal(arrays["poses"], poses)
    assert attrs == {"k": 1}
    g = store.open_zarr(tmp_path / "a.zarr")
    assert g["depth"].chunks == (1, 1, 16, 20)
    assert g["poses"].chunks == (1, 4, 4)
    assert g["depth"].shards is not None


def test_failed_write_leaves_nothing(tmp_path: Path):
    target = tmp_path / "b.zarr"

    class Boom(Exception):
        pass

    with pytest.raises(Boom):
        with store.atomic_path(target) as tmp:
            tmp.mkdir()
            (tmp / "half").write_text("x")
            raise Boom
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_overwrite_is_atomic_replace(tmp_path: Path):
    target = tmp_path / "c.zarr"
    store.write_zarr(target, {"x": np.zeros((2, 3, 3))})
    store.write_zarr(target, {"y": np.ones((2, 3, 3))})
    arrays, _ = store.read_zarr(target)
    assert set(arrays) == {"y"}
    assert [p.name for p in tmp_path.iterdir()] == ["c.zarr"]


def test_clean_stale_temporaries(tmp_path: Path):
    (tmp_path / ".x.zarr.tmp-123-abcd").mkdir()
    (tmp_path / "keep.zarr").mkdir()
    assert store.clean_stale_temporaries(tmp_path) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["keep.zarr"]


def test_manifest_freshness(tmp_path: Path):
    inp = tmp_path / "in.bin"
    inp.write_bytes(b"abc")
    m = store.make_manifest("depth", {"backend": "stereo"}, {"raw": inp})
    store.write_zarr(tmp_path / "out.zarr", {"x": np.zeros((1, 2, 2))}, manifest=m)
    assert store.is_fresh(tmp_path / "out.zarr", store.make_manifest("depth", {"backend": "stereo"}, {"raw": inp}))
    assert not store.is_fresh(tmp_path / "out.zarr", store.make_manifest("depth", {"backend": "sensor"}, {"raw": inp}))
    inp.write_bytes(b"abd")
    assert not store.is_fresh(tmp_path / "out.zarr", store.make_manifest("depth", {"backend": "stereo"}, {"raw": inp}))
    assert not store.is_fresh(tmp_path / "missing.zarr", m)


def test_hash_memo_gives_hash_path_and_reads_only_what_changed(tmp_path: Path):
    files = {}
    for i in range(3):
        d = tmp_path / f"ep{i}.zarr"
        (d / "c").mkdir(parents=True)
        (d / "c" / "0").write_bytes(bytes([i]) * 100)
        (d / "zarr.json").write_text("{}")
        files[i] = d
    memo_path = tmp_path / ".memo.json"
    first = store.HashMemo(memo_path)
    assert [first.hash(d) for d in files.values()] == [store.hash_path(d) for d in files.values()]
    assert first.hashed == 3
    first.save()

    again = store.HashMemo(memo_path)  # a later run: nothing changed, nothing is read
    assert [again.hash(d) for d in files.values()] == [store.hash_path(d) for d in files.values()]
    assert again.hashed == 0

    st = (files[1] / "c" / "0").stat()
    (files[1] / "c" / "0").write_bytes(b"x" * 100)  # same size: the new mtime tells
    os.utime(files[1] / "c" / "0", ns=(st.st_atime_ns, st.st_mtime_ns + 1000))
    (files[2] / "c" / "1").write_bytes(b"y")  # a new file in the tree
    third = store.HashMemo(memo_path)
    assert [third.hash(d) for d in files.values()] == [store.hash_path(d) for d in files.values()]
    assert third.hashed == 2
    third.save()
    assert len(json.loads(memo_path.read_text())) == 3  # only the entries this run used


def test_hash_memo_ignores_a_broken_memo_file(tmp_path: Path):
    (tmp_path / "in.bin").write_bytes(b"abc")
    (tmp_path / ".memo.json").write_text("{not json")
    memo = store.HashMemo(tmp_path / ".memo.json")
    assert memo.hash(tmp_path / "in.bin") == store.hash_path(tmp_path / "in.bin")
    with pytest.raises(FileNotFoundError, match="missing.bin"):
        memo.hash(tmp_path / "missing.bin")
    m = store.make_manifest("depth", {}, {"raw": tmp_path / "in.bin"}, memo)
    assert m == store.make_manifest("depth", {}, {"raw": tmp_path / "in.bin"})


def test_hash_params_is_order_independent():
    assert store.hash_params({"a": 1, "b": [1, 2]}) == store.hash_params({"b": [1, 2], "a": 1})
    assert store.hash_params({"a": 1}) != store.hash_params({"a": 2})


def test_parquet_round_trip(tmp_path: Path):
    p = store.write_table(tmp_path / "t.parquet", {"t": np.arange(4), "err": np.linspace(0, 1, 4)},
                          manifest={"schema": "ocra.artifact/1"})
    cols = store.read_table(p)
    np.testing.assert_array_equal(cols["t"], np.arange(4))
    assert json.loads((tmp_path / "t.parquet.manifest.json").read_text())["schema"] == "ocra.artifact/1"
    assert store.read_manifest(p)["schema"] == "ocra.artifact/1"


def test_metrics_json_sorted(tmp_path: Path):
    p = store.write_json_metrics(tmp_path / "m" / "stack.json", {"b": np.float32(1.5), "a": None})
    assert p.read_text().index('"a"') < p.read_text().index('"b"')
    assert json.loads(p.read_text()) == {"a": None, "b": 1.5}
