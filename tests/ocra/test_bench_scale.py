"""`ocra bench scale`: the growth fits, the CLI's benchmark options, and a real tiny cost curve."""

from __future__ import annotations

import pytest
import typer

from ocra.bench.scale import bench_scale, linear_fit, merge
from ocra.commands.bench import parse_args


def test_linear_fit_recovers_a_line_and_says_how_it_grows():
    fit = linear_fit([6, 12, 24, 48], [10 + 2 * n for n in (6, 12, 24, 48)])
    assert fit["intercept_s"] == pytest.approx(10) and fit["per_episode_s"] == pytest.approx(2)
    assert fit["r2"] == pytest.approx(1.0)
    assert fit["loglog_slope_last"] == pytest.approx(0.870, abs=1e-3)  # log(106 / 58) / log 2 < 1: the intercept
    quadratic = linear_fit([6, 12, 24, 48], [n * n for n in (6, 12, 24, 48)])
    assert quadratic["loglog_slope_last"] == pytest.approx(2.0) and quadratic["r2"] < 1.0


def test_benchmark_options_are_checked_against_the_function():
    assert parse_args(["episodes=[2, 3]", "duration=1.5"], bench_scale) == {"episodes": [2, 3], "duration": 1.5}
    with pytest.raises(typer.BadParameter, match="KEY one of"):
        parse_args(["sizes=[2]"], bench_scale)
    with pytest.raises(ValueError, match="sizes >= 1"):
        bench_scale(episodes=[0, 4])
    with pytest.raises(ValueError, match="unknown \\['render'\\]"):
        bench_scale(episodes=[1, 2], stages=["render"])


def test_runs_at_different_sizes_merge_into_one_curve(tmp_path):
    def part(sizes, secs, added=None):
        return {"task": "stack", "duration_s": 4.5, "train_steps": 10, "episodes": sizes,
                "stage_seconds": {"depth": secs, "dataset": secs}, "add_one_seconds": added or {},
                "episodes_rewritten_by_add": {"depth": 1} if added else {}, "load_average_1min": [1.0] * len(sizes)}

    curve = merge([part([12], [26.0]), part([24], [50.0], {"depth": 5.0}), part([6], [14.0])])
    assert curve["episodes"] == [6, 12, 24] and curve["stage_seconds"]["depth"] == [14.0, 26.0, 50.0]
    assert curve["fits"]["depth"]["per_episode_s"] == pytest.approx(2.0)
    assert curve["incremental_fraction"] == pytest.approx(0.1)  # 5 s of depth's 50 s; dataset is no per-episode stage
    assert curve["add_one_seconds"] == {"depth": 5.0}
    from ocra.bench.scale import plot_curve

    png = plot_curve(curve, tmp_path / "curve.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # measured as one DVC call (the add, then from scratch at N + 1): the fraction is theirs
    calls = {"add_one_call": {"seconds": 6.0}, "from_scratch_call": {"seconds": 48.0}}
    curve = merge([part([12], [26.0]), {**part([24], [50.0], {"depth": 5.0}), **calls}])
    assert curve["incremental_fraction"] == pytest.approx(0.125) and curve["add_one_call"] == calls["add_one_call"]


@pytest.mark.slow
def test_a_tiny_cost_curve_runs_every_stage_at_each_size_and_adds_one_episode():
    # the bench's own machinery on real stages (repo copy, dvc repro per stage and size, the add);
    # that every per-episode stage re-makes only new episodes is tests/stages/test_incremental.py's
    stages = ["simulate", "depth", "tactile_flow"]
    fig = bench_scale(episodes=[1, 2], duration=2.0, stages=stages)
    assert fig["episodes"] == [1, 2]
    assert list(fig["stage_seconds"]) == stages
    assert all(len(v) == 2 and min(v) > 0 for v in fig["stage_seconds"].values())
    assert set(fig["fits"]) == set(stages)
    # the add re-made exactly the new episode in each per-episode stage
    assert fig["episodes_rewritten_by_add"] == {"depth": 1, "tactile_flow": 1}
    # one DVC call ran both per-episode stages, for the add and from scratch
    for call in ("add_one_call", "from_scratch_call"):
        assert list(fig[call]["stage_seconds"]) == ["depth", "tactile_flow"]
        assert fig[call]["seconds"] >= sum(fig[call]["stage_seconds"].values())
    assert fig["incremental_fraction"] == pytest.approx(
        fig["add_one_call"]["seconds"] / fig["from_scratch_call"]["seconds"], abs=1e-3)
    assert 0 < fig["incremental_fraction"] < 1
