"""Record one demonstration from the rig's streams into a raw episode.

Reads ``<task>/rig.json`` (from ``ocra calibrate``) and the sources of the ``record`` section;
writes ``<task>/episodes/<next id>/`` (docs/formats.md):

    <camera>.mp4       one per rig camera, the episode frames (H.264, yuv444p CRF 16)
    tactile.zarr       frames (pad, T, H, W) uint8, lossless; frame 0 is the pads' first
                       (unloaded: start recording before the gripper touches anything)
    timestamps.json    each stream's own timestamp of every episode frame, seconds
    meta.json          task, fps (the reference stream's), n_frames, prompts, source "real",
                       extra: the sources and what was dropped or late

One reader thread per source; the main thread synchronises to the slowest stream
(pipeline/recording/sync.py) and writes frames as they are decided, so memory stays bounded
by the streams' offsets. The episode folder is built under a temporary name and renamed when
complete: a crash or Ctrl-C-before-the-first-frame leaves no half episode.
"""

from __future__ import annotations

import os
import queue
import shutil
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.formats import (
    TACTILE_FILE,
    TIMESTAMPS_FILE,
    TIMESTAMPS_SCHEMA,
    EpisodeMeta,
    Prompts,
    Rig,
    episode_id,
    write_json_atomic,
    write_meta,
)
from pipeline.recording.config import RecordParams
from pipeline.recording.sources import FrameSource, SourceError, open_source
from pipeline.recording.sync import Synchroniser, SyncReport


class RecordError(RuntimeError):
    """The rig and the sources disagree, or a source is missing; the message says which."""


@dataclass
class Recording:
    episode_dir: Path
    n_frames: int
    fps: float
    report: SyncReport
    reference: str  # the slowest stream, whose frames are the episode's


def open_sources(rig: Rig, params: RecordParams) -> dict[str, FrameSource]:
    """A source per rig camera and per rig pad that has one; fails naming the missing one."""
    missing = [c for c in rig.cameras if c not in params.cameras]
    if missing:
        raise RecordError(f"record.cameras has no source for rig camera(s) {', '.join(missing)} "
                          f"(rig.json names {', '.join(rig.cameras)})")
    unknown = [n for n in params.cameras if n not in rig.cameras] + [n for n in params.pads if n not in rig.tactile_pads]
    if unknown:
        raise RecordError(f"record: stream(s) {', '.join(unknown)} are not in rig.json "
                          f"(cameras {', '.join(rig.cameras)}; pads {', '.join(rig.tactile_pads) or 'none'})")
    rs = (params.realsense.width, params.realsense.height, params.realsense.fps)
    opened: dict[str, FrameSource] = {}
    try:
        for group, streams, grey in (("cameras", params.cameras, False), ("pads", params.pads, True)):
            for name, spec in streams.items():
                opened[name] = open_source(name, spec, grey=grey, where=f"record.{group}.{name}", realsense_size=rs)
    except SourceError as e:
        for s in opened.values():
            s.close()
        raise RecordError(str(e)) from None
    return opened


class _VideoSink:
    """An mp4 written frame by frame (the same encoder settings as pipeline.video.write_video)."""

    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        import imageio_ffmpeg

        self._w = imageio_ffmpeg.write_frames(
            str(path), (width, height), fps=fps, codec="libx264", quality=None, pix_fmt_out="yuv444p",
            macro_block_size=1, ffmpeg_log_level="error",
            output_params=["-crf", "16", "-preset", "medium", "-threads", "1", "-g", "10", "-bf", "0"])
        self._w.send(None)

    def write(self, rgb: np.ndarray) -> None:
        self._w.send(np.ascontiguousarray(rgb))

    def close(self) -> None:
        self._w.close()


def _reader(name: str, source: FrameSource, out: queue.Queue, stop: threading.Event) -> None:
    try:
        while not stop.is_set():
            item = source.read()
            if item is None:
                break
            out.put((name, item))
    except Exception as e:  # noqa: BLE001 - reported to the main thread, which stops the recording
        out.put((name, e))
    out.put((name, None))


def _check_size(name: str, frame: np.ndarray, rig: Rig) -> None:
    want = rig.cameras[name] if name in rig.cameras else rig.tactile_pads[name]
    h, w = frame.shape[:2]
    if (w, h) != (want.width, want.height):
        raise RecordError(f"{name}: frames are {w}x{h}, rig.json says {want.width}x{want.height} "
                          "(record at the size the rig was calibrated at)")


class _EpisodeWriter:
    """The episode being written into a temporary folder: videos, pad frames, timestamps."""

    def __init__(self, tmp: Path, rig: Rig, cams: list[str], pads: list[str], fps: float) -> None:
        self.tmp, self.rig, self.cams, self.pads, self.fps = tmp, rig, cams, pads, fps
        self.sinks: dict[str, _VideoSink] = {}
        self.tactile: dict[str, list[np.ndarray]] = {p: [] for p in pads}
        self.stamps: dict[str, list[float]] = {s: [] for s in cams + pads}

    @property
    def n_frames(self) -> int:
        return len(self.stamps[(self.cams + self.pads)[0]])

    def write(self, picks: dict[str, tuple[float, np.ndarray]]) -> None:
        for c in self.cams:
            if c not in self.sinks:
                cam = self.rig.cameras[c]
                self.sinks[c] = _VideoSink(self.tmp / f"{c}.mp4", cam.width, cam.height, self.fps)
            self.sinks[c].write(picks[c][1])
        for p in self.pads:
            self.tactile[p].append(picks[p][1])
        for s, (ts, _) in picks.items():
            self.stamps[s].append(float(ts))

    def close(self) -> None:
        for sink in self.sinks.values():
            sink.close()
        self.sinks.clear()


def _next_episode_dir(task_dir: Path) -> tuple[str, Path]:
    ep_root = task_dir / "episodes"
    ep_root.mkdir(parents=True, exist_ok=True)
    taken = sorted(p.name for p in ep_root.iterdir() if p.is_dir() and not p.name.startswith("."))
    ep_id = episode_id(int(taken[-1]) + 1 if taken and taken[-1].isdigit() else 0)
    tmp = ep_root / f".{ep_id}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    return ep_id, tmp


def record_episode(task_dir: str | os.PathLike, rig: Rig, sources: dict[str, FrameSource], prompts: Prompts,
                   params: RecordParams, *, seconds: float | None = None,
                   on_frame: Callable[[int, dict[str, np.ndarray], SyncReport], None] | None = None,
                   stop: threading.Event | None = None) -> Recording:
    """Record until ``seconds`` of episode time, the sources end, ``stop`` is set or Ctrl-C."""
    task_dir = Path(task_dir)
    ep_id, tmp = _next_episode_dir(task_dir)
    cams = [c for c in rig.cameras if c in sources]
    pads = [p for p in rig.tactile_pads if p in sources]
    reference = min(cams + pads, key=lambda s: sources[s].fps)  # the slowest stream; ties: first camera
    fps = sources[reference].fps
    sync = Synchroniser(cams + pads, reference, params.late_fraction / fps)
    writer = _EpisodeWriter(tmp, rig, cams, pads, fps)
    stop = stop or threading.Event()
    q: queue.Queue = queue.Queue(maxsize=256)
    threads = [threading.Thread(target=_reader, args=(n, s, q, stop), daemon=True) for n, s in sources.items()]
    limit = seconds if seconds is not None else params.seconds
    seen: set[str] = set()
    t0 = None
    try:
        for t in threads:
            t.start()
        alive = len(threads)
        while alive and not stop.is_set() and not sync.finished:
            name, item = q.get()
            if item is None:
                alive -= 1
                sync.end(name)
            elif isinstance(item, Exception):
                raise RecordError(f"{name}: {item}")
            else:
                if name not in seen:
                    _check_size(name, item[1], rig)
                    seen.add(name)
                sync.push(name, *item)
            for t_ref, picks in sync.pop():
                t0 = t_ref if t0 is None else t0
                if t_ref - t0 > limit - 0.5 / fps:  # round(limit * fps) frames
                    stop.set()
                    break
                writer.write(picks)
                if on_frame is not None:
                    on_frame(writer.n_frames - 1, {s: f for s, (_, f) in picks.items()}, sync.report)
    except KeyboardInterrupt:
        pass  # Ctrl-C ends the demonstration: keep what was recorded
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)  # no half episode (the finally stops the readers)
        raise
    finally:
        stop.set()
        writer.close()
        _drain(q, threads)
    if writer.n_frames == 0:
        shutil.rmtree(tmp, ignore_errors=True)
        raise RecordError(f"no episode frame: the streams never overlapped in time ({', '.join(sources)})")
    return _finish(task_dir, tmp, ep_id, prompts, sources, writer, reference, sync.report)


def _drain(q: queue.Queue, threads: list[threading.Thread]) -> None:
    """Let reader threads blocked on a full queue finish."""
    while any(t.is_alive() for t in threads):
        try:
            q.get(timeout=0.05)
        except queue.Empty:
            pass
        for t in threads:
            t.join(timeout=0.01)


def _finish(task_dir: Path, tmp: Path, ep_id: str, prompts: Prompts, sources: dict, writer: _EpisodeWriter,
            reference: str, report: SyncReport) -> Recording:
    from pipeline.store import write_zarr

    n, fps, tactile, stamps = writer.n_frames, writer.fps, writer.tactile, writer.stamps
    if tactile:
        frames = np.stack([np.stack(tactile[p]) for p in tactile])  # (pad, T, H, W)
        write_zarr(tmp / TACTILE_FILE, {"frames": frames}, attrs={"pads": list(tactile)}, frame_axes={"frames": 2})
    write_json_atomic(tmp / TIMESTAMPS_FILE, {"schema": TIMESTAMPS_SCHEMA, "unit": "s", "reference": reference,
                                              "streams": stamps})
    extra = {"sources": {s: str(getattr(src, "spec", s)) for s, src in sources.items()},
             "reference_stream": reference,
             "dropped": {s: k for s, k in report.dropped.items() if k},
             "late": {s: [k for k, _ in v] for s, v in report.late.items() if v}}
    write_meta(tmp, EpisodeMeta(task=task_dir.name, fps=fps, n_frames=n, prompts=prompts, source="real",
                                extra=extra))
    final = task_dir / "episodes" / ep_id
    os.replace(tmp, final)
    return Recording(final, n, fps, report, reference)
