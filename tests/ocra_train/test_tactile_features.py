"""The tactile-feature memo: a hit is the very tensor a fresh run gives; anything it depends on misses."""

from __future__ import annotations

import torch

from ocra_train.tactile_features import MAX_ENTRIES, cache_dir, features_key, memo_features


def _vit(seed: int) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(12, 4))


def _counting(vit, x):
    calls = []

    def compute():
        calls.append(1)
        with torch.inference_mode():
            return vit(x).clone()

    return compute, calls


def test_a_second_call_reads_what_the_first_computed(tmp_path):
    vit, x = _vit(0), torch.randn(5, 3, 4)
    compute, calls = _counting(vit, x)
    a = memo_features(vit, x, compute, "pooling mean", where=tmp_path)
    b = memo_features(vit, x, compute, "pooling mean", where=tmp_path)
    assert len(calls) == 1
    assert torch.equal(a, b) and a.dtype == b.dtype
    with torch.inference_mode():
        assert torch.equal(b, vit(x))  # the same bits as computing it now


def test_weights_input_and_extra_each_change_the_key():
    x = torch.randn(5, 3, 4)
    base = features_key(_vit(0), x, "pooling mean")
    assert features_key(_vit(0), x, "pooling mean") == base
    assert features_key(_vit(1), x, "pooling mean") != base  # another encoder (w/o pretrain's)
    assert features_key(_vit(0), x.flip(-1), "pooling mean") != base  # mirrored fields
    assert features_key(_vit(0), x, "pooling grid4") != base
    assert features_key(_vit(0), x.half(), "pooling mean") != base
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(threads + 1)
        assert features_key(_vit(0), x, "pooling mean") != base  # another summation order
    finally:
        torch.set_num_threads(threads)


def test_a_damaged_entry_is_computed_again(tmp_path):
    vit, x = _vit(0), torch.randn(5, 3, 4)
    compute, calls = _counting(vit, x)
    memo_features(vit, x, compute, where=tmp_path)
    (tmp_path / f"{features_key(vit, x)}.safetensors").write_bytes(b"not a tensor")
    out = memo_features(vit, x, compute, where=tmp_path)
    assert len(calls) == 2 and out.shape == (5, 4)


def test_only_the_most_recent_entries_are_kept(tmp_path):
    x = torch.randn(2, 3, 4)
    for seed in range(MAX_ENTRIES + 3):
        vit = _vit(seed)
        memo_features(vit, x, _counting(vit, x)[0], where=tmp_path)
    assert len(list(tmp_path.glob("*.safetensors"))) == MAX_ENTRIES
    assert not list(tmp_path.glob("*.tmp*"))


def test_the_tests_keep_the_memo_out_of_the_checkout():
    assert "data" not in cache_dir().parts[:1]  # conftest points it at a temporary folder
