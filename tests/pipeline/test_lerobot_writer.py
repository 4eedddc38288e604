"""The LeRobot v3.0 writer: layout, metadata, lossless video, statistics and atomicity."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.lerobot import Feature, LeRobotExportError, aggregate_stats, lerobot_dataset
from pipeline.video import read_video

FEATURES = [Feature("observation.images.cam0", "video", (16, 24, 3)),
            Feature("observation.state", "float32", (3,), ["x", "y", "z"]),
            Feature("observation.point_cloud", "float32", (5, 4), ["point", "xyz_label"]),
            Feature("action", "float32", (2,), ["a", "b"])]


def _episode(rng, T):
    return {"observation.images.cam0": rng.integers(0, 256, (T, 16, 24, 3), dtype=np.uint8),
            "observation.state": rng.normal(size=(T, 3)).astype(np.float32),
            "observation.point_cloud": rng.normal(size=(T, 5, 4)).astype(np.float32),
            "action": rng.normal(size=(T, 2)).astype(np.float32)}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    root = tmp_path_factory.mktemp("lr") / "toy"
    rng = np.random.default_rng(0)
    eps = [_episode(rng, 7), _episode(rng, 5)]
    with lerobot_dataset(root, 20, FEATURES, "test_robot") as w:
        w.add_episode(eps[0], "toy: red cup")
        w.add_episode(eps[1], "toy: blue cup")
    return root, eps


def test_layout_and_info(written):
    root, _ = written
    for rel in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                "data/chunk-000/file-000.parquet", "videos/observation.images.cam0/chunk-000/file-000.mp4"):
        assert (root / rel).is_file(), rel
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 20 and info["robot_type"] == "test_robot"
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (2, 12, 2)
    assert info["features"]["observation.point_cloud"]["shape"] == [5, 4]
    video = info["features"]["observation.images.cam0"]
    assert video["dtype"] == "video" and video["info"]["video.codec"] == "h264"
    assert {"timestamp", "frame_index", "episode_index", "index", "task_index"} <= set(info["features"])
    tasks = pq.read_table(root / "meta/tasks.parquet")  # pandas reads the strings as its index
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["__index_level_0__"]
    assert dict(zip(tasks["__index_level_0__"].to_pylist(), tasks["task_index"].to_pylist())) == {
        "toy: red cup": 0, "toy: blue cup": 1}


def test_frames_and_episode_rows(written):
    root, eps = written
    data = pq.read_table(root / "data/chunk-000/file-000.parquet").to_pydict()
    assert data["index"] == list(range(12)) and data["episode_index"] == [0] * 7 + [1] * 5
    assert data["frame_index"][7:] == list(range(5))
    np.testing.assert_allclose(data["timestamp"][:3], [0.0, 0.05, 0.1], rtol=1e-6)
    cloud = np.asarray(data["observation.point_cloud"], dtype=np.float32)
    assert np.array_equal(cloud, np.concatenate([e["observation.point_cloud"] for e in eps]))
    assert np.array_equal(np.asarray(data["action"], np.float32), np.concatenate([e["action"] for e in eps]))
    rows = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(r["dataset_from_index"], r["dataset_to_index"], r["length"]) for r in rows] == [(0, 7, 7), (7, 12, 5)]
    assert rows[1]["videos/observation.images.cam0/from_timestamp"] == pytest.approx(7 / 20)
    assert rows[1]["videos/observation.images.cam0/to_timestamp"] == pytest.approx(12 / 20)
    assert rows[0]["tasks"] == ["toy: red cup"]
    assert np.allclose(rows[0]["stats/action/mean"], eps[0]["action"].mean(axis=0))


def test_video_is_lossless(written):
    root, eps = written
    frames = read_video(root / "videos/observation.images.cam0/chunk-000/file-000.mp4")
    assert np.array_equal(frames, np.concatenate([e["observation.images.cam0"] for e in eps]))


def test_stats_follow_lerobot_conventions(written):
    root, eps = written
    stats = json.loads((root / "meta/stats.json").read_text())
    allc = np.concatenate([e["observation.point_cloud"] for e in eps]).astype(np.float64)
    assert np.allclose(stats["observation.point_cloud"]["mean"], allc.mean(axis=0))  # reduced over frames only
    assert np.allclose(stats["observation.point_cloud"]["std"], allc.std(axis=0))
    assert stats["observation.point_cloud"]["count"] == [12]
    img = stats["observation.images.cam0"]
    assert np.asarray(img["mean"]).shape == (3, 1, 1) and 0.0 <= np.min(img["min"]) <= np.max(img["max"]) <= 1.0
    assert set(stats["action"]) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}


def test_aggregate_is_the_pooled_statistic():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(10, 2)), rng.normal(3.0, 2.0, size=(30, 2))
    per = [{"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0), "count": np.array([len(x)])}
           for x in (a, b)]
    agg = aggregate_stats(per)
    both = np.concatenate([a, b])
    assert np.allclose(agg["mean"], both.mean(0)) and np.allclose(agg["std"], both.std(0)) and agg["count"][0] == 40


def test_bad_episode_leaves_nothing(tmp_path):
    root = tmp_path / "bad"
    rng = np.random.default_rng(2)
    ep = _episode(rng, 4)
    ep["action"] = ep["action"][:, :1]
    with pytest.raises(LeRobotExportError, match="'action' frames are"):
        with lerobot_dataset(root, 20, FEATURES) as w:
            w.add_episode(_episode(rng, 4), "ok")
            w.add_episode(ep, "bad")
    assert not root.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(LeRobotExportError, match="cannot contain '/'"):
        Feature("observation/state", "float32", (3,))


def test_image_stats_from_histograms_match_numpy():
    from pipeline.lerobot import _image_stats

    frames = np.random.default_rng(3).integers(0, 256, (4, 9, 7, 3), dtype=np.uint8)
    stats = _image_stats(frames)
    px = frames.reshape(-1, 3) / 255.0
    for name, ref in (("min", px.min(0)), ("max", px.max(0)), ("mean", px.mean(0)), ("std", px.std(0)),
                      ("q50", np.quantile(px, 0.5, axis=0, method="inverted_cdf")),
                      ("q99", np.quantile(px, 0.99, axis=0, method="inverted_cdf"))):
        assert np.allclose(stats[name].ravel(), ref), name
    assert stats["count"][0] == 4
