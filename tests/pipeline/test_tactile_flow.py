"""DIS displacement fields from tactile frames, and the tactile_flow stage on a tiny episode."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pipeline.tactile.config import TactileFlowParams  # noqa: E402
from pipeline.tactile.flow import epe_stats, flow_from_reference, pool_flow  # noqa: E402
from sim.tactile.config import TactileSensorParams  # noqa: E402
from sim.tactile.render import make_particles, render_frame  # noqa: E402

P = TactileSensorParams()


def shifted_frames(shifts) -> np.ndarray:
    """Particle images of the sensor model, all particles moved by each (dx, dy)."""
    parts = make_particles(np.random.default_rng(0), P)
    frames = [render_frame(parts, None if s is None else np.broadcast_to(np.array(s, float), parts.xy.shape), P, k,
                           np.random.default_rng(k)) for k, s in enumerate(shifts)]
    return np.stack(frames)


def test_dis_recovers_subpixel_motion():
    frames = shifted_frames([None, (0.4, -0.25), (1.7, 0.9)])
    flow = flow_from_reference(frames, TactileFlowParams())
    assert flow.shape == (3, 240, 320, 2) and flow.dtype == np.float32
    assert not flow[0].any()
    inner = (slice(20, -20), slice(20, -20))
    for t, s in ((1, (0.4, -0.25)), (2, (1.7, 0.9))):
        true = np.broadcast_to(np.array(s, np.float32), flow[t].shape)
        st = epe_stats(flow[t][inner], true[inner])
        assert st["epe_px_median_loaded"] < 0.1


def test_warm_start_follows_large_motion():
    steps = [None] + [(4.0 * k, 0.0) for k in range(1, 7)]  # up to 24 px
    frames = shifted_frames(steps)
    warm = flow_from_reference(frames, TactileFlowParams(warm_start=True))
    inner = (slice(30, -30), slice(40, -40))
    assert np.median(warm[-1][inner][..., 0]) == pytest.approx(24.0, abs=0.3)


def test_pool_flow_and_epe_stats():
    f = np.zeros((2, 16, 24, 2), np.float32)
    f[..., 0] = 1.0
    f[1, :8, :8, 1] = 2.0
    c = pool_flow(f, 8)
    assert c.shape == (2, 2, 2, 3)
    np.testing.assert_allclose(c[1, 1], [[2, 0, 0], [0, 0, 0]])
    s = epe_stats(f + 0.1, f, loaded_threshold_px=0.5)
    assert s["epe_px_median_loaded"] == pytest.approx(np.hypot(0.1, 0.1), rel=1e-4)
    assert s["loaded_px"] == f[..., 0].size
    with pytest.raises(ValueError):
        pool_flow(f, 5)
    with pytest.raises(ValueError):
        flow_from_reference(np.zeros((2, 8, 8), np.float32))


def test_stage_writes_flow_and_epe_metrics(tmp_path):
    from pipeline.formats import EpisodeMeta, Episode, Prompts, episode_id, write_meta
    from pipeline.store import read_zarr, write_zarr
    from stages.tactile_flow import run

    task = tmp_path / "toy"
    ep_dir = task / "episodes" / episode_id(0)
    frames = shifted_frames([None, (0.6, 0.3), (1.2, 0.6)])
    write_meta(ep_dir, EpisodeMeta("toy", 20.0, 3, Prompts("red cup"), "sim", seed=0))
    write_zarr(ep_dir / "tactile.zarr", {"frames": np.stack([frames, frames])}, attrs={"pads": ["left", "right"]})
    disp = np.zeros((2, 3, 240, 320, 2), np.float16)
    disp[:, 1] = (0.6, 0.3)
    disp[:, 2] = (1.2, 0.6)
    write_zarr(ep_dir / "truth" / "truth.zarr", {"tactile_displacement": disp}, attrs={"schema": "ocra.truth/1"})
    metrics = run(task, tmp_path / "out", TactileFlowParams(), workers=1)
    arrays, attrs = read_zarr(tmp_path / "out" / f"{episode_id(0)}.zarr")
    assert arrays["flow"].shape == (2, 3, 240, 320, 2) and attrs["pads"] == ["left", "right"]
    assert metrics["dis_epe_px_median"] < 0.15
    assert metrics["episodes"] == 1
    assert Episode(task, episode_id(0)).has_truth
    # the timing is reported, but the artifact's bytes must not hold it (same inputs, same md5)
    assert metrics["ms_per_pad_frame"] > 0
    run(task, tmp_path / "again", TactileFlowParams(), workers=1)
    first, again = (tmp_path / d / f"{episode_id(0)}.zarr" for d in ("out", "again"))
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert files and all((first / f).read_bytes() == (again / f).read_bytes() for f in files)
