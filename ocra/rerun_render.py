"""One frame of a Rerun recording drawn as a PNG, from the data the .rrd holds.

Everything comes back out of the recording through rerun's own reader (rerun.chunk.RrdReader):
image buffers with their formats, the embedded camera video (decoded at the frame the video
reference points to), the labelled cloud and the trajectory's path. It is not a screenshot of
the Rerun viewer (that needs a GPU window); it shows the same logged values, laid out as a
contact sheet for the docs.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

# rerun's ChannelDatatype codes for the buffers we log
_DTYPES = {6: np.uint8, 7: np.int8, 8: np.uint16, 9: np.int16, 10: np.uint32, 11: np.int32, 34: np.float32}


def _chunks(path: Path):
    from ocra.rerun_view import _rerun

    return list(_rerun().chunk.RrdReader(str(path)).stream())


def row_at(chunks, entity: str, timeline: str, t: int | None) -> dict:
    """The components logged to `entity` at `timeline == t` (t None: its static components)."""
    entity = "/" + entity.lstrip("/")
    for ch in chunks:
        if ch.entity_path != entity or (t is None) != ch.is_static:
            continue
        batch = ch.to_record_batch()
        if t is None:
            return {n: batch.column(n).to_pylist()[0] for n in batch.schema.names if n != "log_time"}
        if timeline not in batch.schema.names:
            continue
        times = batch.column(timeline).to_pylist()
        if t in times:
            i = times.index(t)
            return {n: batch.column(n)[i].as_py() for n in batch.schema.names if n != "log_time"}
    raise KeyError(f"nothing logged to {entity} at {timeline}={t}")


def _image(row: dict, archetype: str) -> np.ndarray:
    fmt = row[f"{archetype}:format"][0]
    buf = np.asarray(row[f"{archetype}:buffer"][0], np.uint8)
    arr = buf.view(_DTYPES[fmt["channel_datatype"]])
    channels = arr.size // (fmt["width"] * fmt["height"])
    return arr.reshape(fmt["height"], fmt["width"], *(() if channels == 1 else (channels,)))


def video_frame(chunks, entity: str, frame: int) -> np.ndarray:
    """Decode the embedded video asset at the frame its reference for `frame` names."""
    from pipeline.video import read_video

    blob = np.asarray(row_at(chunks, entity, "frame", None)["AssetVideo:blob"][0], np.uint8)
    stamp = row_at(chunks, entity, "frame", frame)["VideoFrameReference:timestamp"][0]
    stamps = sorted({s for ch in chunks if ch.entity_path == "/" + entity and not ch.is_static
                     for row in ch.to_record_batch().column("VideoFrameReference:timestamp").to_pylist()
                     for s in row})
    with tempfile.TemporaryDirectory() as tmp:
        mp4 = Path(tmp) / "v.mp4"
        mp4.write_bytes(blob.tobytes())
        return read_video(mp4)[stamps.index(stamp)]


def render_episode_frame(rrd: Path, frame: int, out_png: Path, cam: str = "cam0", pad: str = "left") -> Path:
    """A contact sheet of frame `frame` of an episode recording: RGB, depth and masks of `cam`,
    the pad's particle image and normal-force map, and the object cloud with the trajectory (top view)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chunks = _chunks(rrd)
    base = f"world/cameras/{cam}"
    panels = []
    for title, get in (
        (f"{cam} RGB (video asset)", lambda: video_frame(chunks, f"{base}/rgb", frame)),
        (f"{cam} depth (m)", lambda: _image(row_at(chunks, f"{base}/depth", "frame", frame), "DepthImage") / 1000.0),
        (f"{cam} masks", lambda: _image(row_at(chunks, f"{base}/masks", "frame", frame), "SegmentationImage")),
        (f"{pad} pad particles", lambda: _image(row_at(chunks, f"tactile/{pad}/particles", "frame", frame), "Image")),
        (f"{pad} pad normal force", lambda: _image(row_at(chunks, f"tactile/{pad}/normal", "frame", frame), "Image")),
    ):
        try:
            panels.append((title, get()))
        except KeyError:
            continue
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(3.2 * (len(panels) + 1), 3.4))
    for ax, (title, img) in zip(axes, panels):
        cmap = "viridis" if "depth" in title else ("tab10" if "masks" in title else ("gray" if img.ndim == 2 else None))
        ax.imshow(img, cmap=cmap, interpolation="nearest", **({"vmin": 0, "vmax": 9} if cmap == "tab10" else {}))
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    ax = axes[-1]
    try:
        cloud = row_at(chunks, "world/object_cloud", "frame", frame)
        pts = np.asarray(cloud["Points3D:positions"], np.float32)
        ax.scatter(pts[:, 0], pts[:, 1], c=np.asarray(cloud["Points3D:class_ids"]), s=1, cmap="tab10", vmin=0, vmax=9)
    except KeyError:
        pass
    try:
        strip = row_at(chunks, "world/object_path", "frame", None)["LineStrips3D:strips"]
        while not (isinstance(strip[0], list) and len(strip[0]) == 3 and not isinstance(strip[0][0], list)):
            strip = strip[0]  # [[strip]] -> (n, 3) points
        path = np.asarray(strip, np.float64)
        ax.plot(path[:, 0], path[:, 1], color="orange", lw=1.5, label="object path")
        ax.legend(fontsize=7, loc="lower right")
    except KeyError:
        pass
    ax.set_title("object cloud + path (top view)", fontsize=9)
    ax.set_aspect("equal")
    fig.suptitle(f"{Path(rrd).name}, frame {frame} (drawn from the recording's logged data)", fontsize=10)
    fig.tight_layout()
    Path(out_png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return Path(out_png)
