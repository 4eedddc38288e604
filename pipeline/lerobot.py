"""Write a LeRobot dataset (codebase v3.0 layout) with pyarrow and ffmpeg; no LeRobot import.

Layout written under `root` (LeRobot's published v3.0 layout, one chunk of files per kind):

    meta/info.json                              codebase_version "v3.0", fps, totals, paths, features
    meta/stats.json                             per feature: min, max, mean, std, count, q01..q99
    meta/tasks.parquet                          index: task string, column task_index
    meta/episodes/chunk-000/file-000.parquet    one row per episode: length, tasks, where its data
                                                and video frames are, and its own stats/<key>/<stat>
    data/chunk-000/file-NNN.parquet             one row per frame: every non-video feature plus
                                                timestamp, frame_index, episode_index, index, task_index
    videos/<key>/chunk-000/file-NNN.mp4         every episode's frames of one camera, back to back;
                                                the episode row says from_timestamp/to_timestamp

Video is H.264 RGB (libx264rgb, qp 0): lossless, so the frames LeRobot's decoder returns equal
the arrays we wrote. Statistics follow LeRobot's conventions: reduced over frames only (a
(T, N, 4) cloud has (N, 4) stats), images per channel in [0, 1] with shape (3, 1, 1), the
dataset's figures aggregated from the episodes' (count-weighted mean, pooled variance, mean
quantiles). The whole dataset is built in a temporary sibling folder and renamed into place,
so a failed or killed export leaves nothing under `root`.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder (LeRobot's default)
DATA_FILE_SIZE_MB = 100
VIDEO_FILE_SIZE_MB = 200
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
INDEX_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"


class LeRobotExportError(ValueError):
    """An episode does not match the declared features; the message names episode, key and shape."""


@dataclass(frozen=True)
class Feature:
    """One LeRobot feature: `dtype` "video" for RGB (H, W, 3) uint8 frames, else a numpy dtype name."""

    key: str
    dtype: str
    shape: tuple[int, ...]
    names: list[str] | None = None

    def __post_init__(self) -> None:
        if "/" in self.key:
            raise LeRobotExportError(f"feature name {self.key!r}: LeRobot feature names cannot contain '/'")
        if self.dtype == "video" and (len(self.shape) != 3 or self.shape[-1] != 3):
            raise LeRobotExportError(f"feature {self.key}: a video is (height, width, 3), got {self.shape}")

    def info(self) -> dict:
        names = self.names
        if names is None and self.dtype == "video":
            names = ["height", "width", "channels"]
        return {"dtype": self.dtype, "shape": list(self.shape), "names": names}


def _frame_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's per-episode statistics of (T, ...) values, reduced over frames."""
    v = values.astype(np.float64)
    stats = {"min": v.min(axis=0), "max": v.max(axis=0), "mean": v.mean(axis=0), "std": v.std(axis=0),
             "count": np.array([len(v)])}
    for q, qv in zip(QUANTILES, np.quantile(v, QUANTILES, axis=0)):
        stats[f"q{int(round(q * 100)):02d}"] = qv
    return stats


def _image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel statistics of (T, H, W, 3) uint8 frames in [0, 1], shaped (3, 1, 1) like LeRobot's.
    Exact, from each channel's 256-level histogram (quantiles: the lowest level whose cumulative
    share reaches q, i.e. numpy's "inverted_cdf"); a histogram is ~50x cheaper than sorting pixels."""
    pixels = frames.reshape(-1, 3)
    hist = np.stack([np.bincount(pixels[:, c], minlength=256) for c in range(3)]).astype(np.float64)
    n = hist[0].sum()
    levels = np.arange(256) / 255.0
    mean = hist @ levels / n
    std = np.sqrt(np.maximum(hist @ levels**2 / n - mean**2, 0.0))
    present = hist > 0
    stats = {"min": levels[present.argmax(axis=1)], "max": levels[255 - present[:, ::-1].argmax(axis=1)],
             "mean": mean, "std": std}
    cdf = np.cumsum(hist, axis=1) / n
    for q in QUANTILES:
        stats[f"q{int(round(q * 100)):02d}"] = levels[(cdf >= q - 1e-12).argmax(axis=1)]
    out = {k: v.reshape(3, 1, 1) for k, v in stats.items()}
    out["count"] = np.array([len(frames)])
    return out


def aggregate_stats(per_episode: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The dataset's statistics from its episodes': what LeRobot's aggregation computes."""
    counts = np.array([float(s["count"][0]) for s in per_episode])
    total = counts.sum()
    w = counts / total
    means = np.stack([s["mean"] for s in per_episode])
    shape = (-1,) + (1,) * (means.ndim - 1)
    mean = (means * w.reshape(shape)).sum(axis=0)
    var = ((np.stack([s["std"] for s in per_episode]) ** 2 + (means - mean) ** 2) * w.reshape(shape)).sum(axis=0)
    out = {"min": np.min([s["min"] for s in per_episode], axis=0), "max": np.max([s["max"] for s in per_episode], axis=0),
           "mean": mean, "std": np.sqrt(var), "count": np.array([int(total)])}
    for key in per_episode[0]:
        if key.startswith("q"):
            out[key] = (np.stack([s[key] for s in per_episode]) * w.reshape(shape)).sum(axis=0)
    return out


def _arrow_column(values: np.ndarray, dtype: str):
    """(T, ...) values as the Arrow type Hugging Face datasets reads for the feature's shape:
    a scalar, a fixed-size list (1-D) or nested lists (2-D to 5-D, datasets' ArrayND)."""
    import pyarrow as pa

    v = np.ascontiguousarray(values, dtype=np.dtype(dtype))
    if v.ndim == 1:
        return pa.array(v)
    if v.ndim == 2:
        return pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1])
    arr = pa.array(v.reshape(-1))
    for size in reversed(v.shape[2:]):
        arr = pa.FixedSizeListArray.from_arrays(arr, size)
    # the frame's outermost axis is a variable list in datasets' ArrayND storage
    offsets = pa.array(np.arange(0, v.shape[0] * v.shape[1] + 1, v.shape[1], dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, arr)


def _ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


class _VideoStream:
    """One camera's frames, encoded losslessly as they come into the current mp4 file."""

    def __init__(self, path: Path, height: int, width: int, fps: float):
        import imageio_ffmpeg

        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.frames = path, 0
        self._gen = imageio_ffmpeg.write_frames(
            str(path), (width, height), fps=fps, codec="libx264rgb", pix_fmt_in="rgb24", pix_fmt_out="rgb24",
            quality=None, macro_block_size=1, ffmpeg_log_level="error",
            output_params=["-qp", "0", "-preset", "veryfast", "-g", "10", "-bf", "0", "-threads", "1"])
        self._gen.send(None)

    def write(self, frames: np.ndarray) -> None:
        for f in frames:
            self._gen.send(np.ascontiguousarray(f))
        self.frames += len(frames)

    def close(self) -> None:
        self._gen.close()


def probe_video(path: Path) -> dict:
    """The codec and pixel format the mp4's video stream declares (what LeRobot's info records)."""
    res = subprocess.run([_ffmpeg(), "-hide_banner", "-i", str(path)], capture_output=True, text=True)
    m = re.search(r"Video: (\w+)[^,]*, (\w+)", res.stderr)
    if not m:
        raise LeRobotExportError(f"{path}: ffmpeg finds no video stream ({res.stderr.strip()[-200:]})")
    return {"codec": m.group(1), "pix_fmt": m.group(2)}


@dataclass
class LeRobotWriter:
    """Builds one LeRobot v3.0 dataset under a temporary `root`; use :func:`lerobot_dataset`."""

    root: Path
    fps: int
    features: Sequence[Feature]
    robot_type: str | None = None
    _episodes: list[dict] = field(default_factory=list)
    _stats: list[dict] = field(default_factory=list)
    _tasks: dict[str, int] = field(default_factory=dict)
    _videos: dict[str, _VideoStream] = field(default_factory=dict)
    _video_file: dict[str, int] = field(default_factory=dict)
    _data_writer: object = None
    _data_file: int = 0
    _frames: int = 0

    @property
    def video_keys(self) -> list[str]:
        return [f.key for f in self.features if f.dtype == "video"]

    def add_episode(self, arrays: Mapping[str, np.ndarray], task: str, name: str = "") -> None:
        """Append one episode: `arrays` holds every feature as (T, *shape)."""
        ep_index = len(self._episodes)
        where = f"episode {ep_index}{f' ({name})' if name else ''}"
        T = self._check(arrays, where)
        task_index = self._tasks.setdefault(task, len(self._tasks))
        row: dict = {"episode_index": ep_index, "tasks": [task], "length": T}
        row.update(self._write_data(arrays, T, ep_index, task_index))
        for key in self.video_keys:
            row.update(self._write_video(key, arrays[key]))
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        stats = {f.key: (_image_stats(arrays[f.key]) if f.dtype == "video" else _frame_stats(arrays[f.key]))
                 for f in self.features}
        t = np.arange(T, dtype=np.float32) / self.fps
        stats["timestamp"] = _frame_stats(t[:, None])
        for k, v in (("frame_index", np.arange(T)), ("episode_index", np.full(T, ep_index)),
                     ("index", np.arange(self._frames - T, self._frames)), ("task_index", np.full(T, task_index))):
            stats[k] = _frame_stats(v[:, None])
        self._episodes.append(row)
        self._stats.append(stats)

    def _check(self, arrays: Mapping[str, np.ndarray], where: str) -> int:
        missing = [f.key for f in self.features if f.key not in arrays]
        if missing:
            raise LeRobotExportError(f"{where}: missing features {missing}")
        lengths = {len(arrays[f.key]) for f in self.features}
        if len(lengths) != 1 or 0 in lengths:
            raise LeRobotExportError(f"{where}: features have different or zero frame counts {sorted(lengths)}")
        for f in self.features:
            a = np.asarray(arrays[f.key])
            if tuple(a.shape[1:]) != tuple(f.shape):
                raise LeRobotExportError(f"{where}: '{f.key}' frames are {a.shape[1:]}, declared {f.shape}")
            if f.dtype == "video" and a.dtype != np.uint8:
                raise LeRobotExportError(f"{where}: '{f.key}' must be uint8 RGB, got {a.dtype}")
            if f.dtype != "video" and np.issubdtype(a.dtype, np.floating) and not np.all(np.isfinite(a)):
                raise LeRobotExportError(f"{where}: '{f.key}' has non-finite values")
        return lengths.pop()

    def _write_data(self, arrays: Mapping[str, np.ndarray], T: int, ep_index: int, task_index: int) -> dict:
        import pyarrow as pa
        import pyarrow.parquet as pq

        start = self._frames
        cols = {f.key: _arrow_column(arrays[f.key], f.dtype) for f in self.features if f.dtype != "video"}
        cols.update({
            "timestamp": pa.array(np.arange(T, dtype=np.float32) / np.float32(self.fps)),
            "frame_index": pa.array(np.arange(T, dtype=np.int64)),
            "episode_index": pa.array(np.full(T, ep_index, dtype=np.int64)),
            "index": pa.array(np.arange(start, start + T, dtype=np.int64)),
            "task_index": pa.array(np.full(T, task_index, dtype=np.int64)),
        })
        table = pa.table(cols)
        path = self.root / DATA_PATH.format(chunk_index=0, file_index=self._data_file)
        if self._data_writer is not None and _size_mb(path) >= DATA_FILE_SIZE_MB:
            self._data_writer.close()
            self._data_writer, self._data_file = None, self._data_file + 1
            path = self.root / DATA_PATH.format(chunk_index=0, file_index=self._data_file)
        if self._data_writer is None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._data_writer = pq.ParquetWriter(path, table.schema, compression="snappy")
        self._data_writer.write_table(table)
        self._frames += T
        return {"data/chunk_index": 0, "data/file_index": self._data_file,
                "dataset_from_index": start, "dataset_to_index": start + T}

    def _write_video(self, key: str, frames: np.ndarray) -> dict:
        stream = self._videos.get(key)
        if stream is not None and _size_mb(stream.path) >= VIDEO_FILE_SIZE_MB:
            stream.close()
            stream = None
            self._video_file[key] += 1
        if stream is None:
            file_index = self._video_file.setdefault(key, 0)
            path = self.root / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=file_index)
            stream = self._videos[key] = _VideoStream(path, frames.shape[1], frames.shape[2], self.fps)
        start = stream.frames
        stream.write(frames)
        return {f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": self._video_file[key],
                f"videos/{key}/from_timestamp": start / self.fps,
                f"videos/{key}/to_timestamp": stream.frames / self.fps}

    def close_streams(self) -> None:
        for s in self._videos.values():
            s.close()
        if self._data_writer is not None:
            self._data_writer.close()
            self._data_writer = None

    def finalize(self) -> dict:
        """Close the files and write meta/; returns {episodes, frames}."""
        if not self._episodes:
            raise LeRobotExportError("no episodes were added: a LeRobot dataset needs at least one")
        self.close_streams()
        self._write_episodes_meta()
        self._write_tasks()
        stats = {k: aggregate_stats([s[k] for s in self._stats]) for k in self._stats[0]}
        _write_json(self.root / "meta/stats.json", {k: {n: v.tolist() for n, v in s.items()} for k, s in stats.items()})
        _write_json(self.root / "meta/info.json", self._info())
        return {"episodes": len(self._episodes), "frames": self._frames}

    def _info(self) -> dict:
        features = {}
        for f in self.features:
            features[f.key] = f.info()
            if f.dtype == "video":
                probe = probe_video(self.root / VIDEO_PATH.format(video_key=f.key, chunk_index=0, file_index=0))
                features[f.key]["info"] = {
                    "video.height": f.shape[0], "video.width": f.shape[1], "video.codec": probe["codec"],
                    "video.pix_fmt": probe["pix_fmt"], "video.is_depth_map": False, "video.fps": self.fps,
                    "video.channels": 3, "has_audio": False}
        features.update(INDEX_FEATURES)
        return {
            "codebase_version": CODEBASE_VERSION, "robot_type": self.robot_type,
            "total_episodes": len(self._episodes), "total_frames": self._frames, "total_tasks": len(self._tasks),
            "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILE_SIZE_MB,
            "video_files_size_in_mb": VIDEO_FILE_SIZE_MB, "fps": self.fps,
            "splits": {"train": f"0:{len(self._episodes)}"}, "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.video_keys else None, "features": features,
        }

    def _write_episodes_meta(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols: dict[str, list] = {k: [r[k] for r in self._episodes] for k in self._episodes[0]}
        for key in self._stats[0]:
            for name in self._stats[0][key]:
                cols[f"stats/{key}/{name}"] = [s[key][name].tolist() for s in self._stats]
        table = pa.table({k: pa.array(v) for k, v in cols.items()})
        path = self.root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)

    def _write_tasks(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        tasks = sorted(self._tasks, key=self._tasks.get)
        # pandas' DataFrame({"task_index": ...}, index=tasks).to_parquet(), written with pyarrow:
        # the task strings are the (named) index column
        table = pa.table({"task_index": pa.array([self._tasks[t] for t in tasks], pa.int64()),
                          "__index_level_0__": pa.array(tasks, pa.string())})
        pandas_meta = {"index_columns": ["__index_level_0__"], "column_indexes": [], "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None}], "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": "2.2.0"}
        table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
        path = self.root / "meta/tasks.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)


def _size_mb(path: Path) -> float:
    """A growing file's size so far (ffmpeg and the parquet writer buffer: it may not exist yet)."""
    return path.stat().st_size / 2**20 if path.exists() else 0.0


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))


@contextmanager
def lerobot_dataset(root: str | os.PathLike, fps: int, features: Sequence[Feature],
                    robot_type: str | None = None) -> Iterator[LeRobotWriter]:
    """Yield a writer that builds the dataset in a temporary sibling of `root`; on a clean exit
    the writer is finalised and the folder renamed to `root` (replacing an old export)."""
    from pipeline.store import atomic_path

    with atomic_path(root) as tmp:
        writer = LeRobotWriter(Path(tmp), int(fps), list(features), robot_type)
        try:
            yield writer
            writer.finalize()
        finally:
            writer.close_streams()
