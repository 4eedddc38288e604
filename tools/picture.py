"""What the docs' pictures share (run from the repository root: `python tools/<task>_picture.py`):
pyplot on the Agg backend (`from picture import plt`), one demonstration's cam0 video and object
poses from the truth, cam0 at chosen moments in a row, and the PNG written atomically.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: the pictures are written on machines without a display

import matplotlib.pyplot as plt  # noqa: E402, F401  (the scripts take pyplot from here, after the backend)
import numpy as np  # noqa: E402

from pipeline.formats import TRUTH_DIR, TRUTH_FILE, episode_id  # noqa: E402
from pipeline.store import atomic_path, read_zarr  # noqa: E402
from pipeline.video import read_video  # noqa: E402


def episode_parser(doc: str, task: str, episode: int, out: str) -> argparse.ArgumentParser:
    """--episode, --raw (the simulate stage's folder) and --out, for a picture of one demonstration."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--episode", type=int, default=episode)
    ap.add_argument("--raw", type=Path, default=Path("data/raw") / task)
    ap.add_argument("--out", type=Path, default=Path(out))
    return ap


def read_episode(ep: Path) -> tuple[dict, np.ndarray, np.ndarray]:
    """(meta.json, cam0's frames, the truth's object poses (T, objects, 4, 4)) of an episode folder."""
    meta = json.loads((ep / "meta.json").read_text())
    arrays, _ = read_zarr(ep / TRUTH_DIR / TRUTH_FILE, ["object_poses"])
    return meta, read_video(ep / "cam0.mp4"), arrays["object_poses"]


def read_raw_episode(raw: Path, index: int) -> tuple[dict, np.ndarray, np.ndarray]:
    return read_episode(raw / "episodes" / episode_id(index))


def moments_row(fig, video: np.ndarray, moments: list[tuple[int, str]], fps: float, rows: int = 2) -> None:
    """cam0 at each (frame, title) of `moments`, across the first of `rows` rows of `fig`."""
    for k, (i, title) in enumerate(moments):
        a = fig.add_subplot(rows, len(moments), k + 1)
        a.imshow(video[i])
        a.set_title(f"{title} ({i / fps:.1f} s)", fontsize=9)
        a.axis("off")


def save_png(fig, out: Path, dpi: int) -> None:
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    print(out)
