"""Artifact store: Zarr v3 arrays and Parquet tables, written atomically, each with a manifest.

An artifact is a directory (`<name>.zarr`) or a file (`<name>.parquet`). Writers build it under a
temporary name beside the target and rename it into place, so a killed stage never leaves half
an artifact. Each artifact carries a manifest (schema, stage, params hash, input hashes) so a
stage can skip an episode whose inputs and params have not changed (`is_fresh`).

Layout of arrays: chunk = one frame (every axis before the last two image axes is 1), shard =
the whole array up to ~64 MB, blosc-zstd with shuffle (FACTS.md: fastest and smallest).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import uuid
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

# The manifest sits inside each artifact's group by design; zarr lists it as an unknown object.
warnings.filterwarnings("ignore", message=r"Object at manifest\.json is not recognized")

MANIFEST_SCHEMA = "ocra.artifact/1"
MANIFEST_NAME = "manifest.json"
_SHARD_BYTES = 64 * 2**20


# ----------------------------------------------------------------------------- hashing


def hash_params(params: Any) -> str:
    """Stable hash of a JSON-able parameter structure (dataclasses via their dicts)."""
    blob = json.dumps(params, sort_keys=True, default=_jsonable, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _jsonable(o: Any) -> Any:
    import dataclasses

    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)
    if isinstance(o, (np.ndarray, np.generic)):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"cannot hash {type(o).__name__}")


def hash_path(path: str | os.PathLike) -> str:
    """Content hash of a file, or of a directory tree (relative names + contents, sorted)."""
    path = Path(path)
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    if not path.exists():
        raise FileNotFoundError(f"{path}: cannot hash a missing input")
    for f in files:
        if f.name == MANIFEST_NAME and f.parent != path.parent:
            continue  # an input's own manifest does not change its content
        h.update(str(f.relative_to(path) if f != path else f.name).encode())
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def _tree_signature(path: Path) -> str:
    """What the file system says about every file `hash_path` would read (relative name, size,
    mtime in ns, inode), hashed: read from the directory entries alone, not from the contents."""
    h = hashlib.sha256(str(path.resolve()).encode())
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        st, name = f.stat(), f.relative_to(path) if f != path else f.name
        h.update(f"\0{name}\0{st.st_size}\0{st.st_mtime_ns}\0{st.st_ino}".encode())
    return h.hexdigest()[:24]


class HashMemo:
    """Content hashes (`hash_path`) remembered by each input's file-system signature, so a stage
    re-run re-reads only the inputs that changed since it last hashed them. Without it, adding
    one episode re-hashed every episode's inputs (gigabytes of pad flow for tactile_forces), a
    cost that grew with the task. The bet is DVC's own (its state database keys file hashes by
    size, mtime and inode): a file rewritten in place within the same nanosecond, to the same
    size, would be missed. `save()` keeps only the entries this run used."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        try:
            old = json.loads(self.path.read_text())
        except (OSError, json.JSONDecodeError):
            old = {}
        self._old: dict[str, str] = old if isinstance(old, dict) else {}
        self._used: dict[str, str] = {}
        self.hashed = 0  # inputs whose contents were read this run

    def hash(self, path: str | os.PathLike) -> str:
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path}: cannot hash a missing input")
        key = _tree_signature(path)
        digest = self._used.get(key) or self._old.get(key)
        if digest is None:
            digest = hash_path(path)
            self.hashed += 1
        self._used[key] = digest
        return digest

    def save(self) -> None:
        if self._used != self._old:
            with atomic_path(self.path) as tmp:
                tmp.write_text(json.dumps(self._used, indent=0, sort_keys=True) + "\n")


# ----------------------------------------------------------------------------- atomic writes


def _tmp_sibling(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary sibling path; on success it replaces `path` (file or directory)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_sibling(path)
    try:
        yield tmp
        if path.is_dir() and not path.is_symlink():
            trash = _tmp_sibling(path)
            os.replace(path, trash)
            os.replace(tmp, path)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        elif tmp.exists():
            tmp.unlink()
        raise


def clean_stale_temporaries(folder: str | os.PathLike) -> int:
    """Remove temporaries a killed writer left behind (they never carry a final name)."""
    n = 0
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    for p in folder.glob(".*.tmp-*"):
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
        n += 1
    return n


# ----------------------------------------------------------------------------- manifest


def ocra_version() -> str:
    """The installed distribution's version (pyproject.toml), read from its metadata: the
    pipeline imports nothing above it, so not from `ocra.__version__`."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ocra")
    except PackageNotFoundError:  # a source tree that was never installed
        return "unknown"


def make_manifest(stage: str, params: Any, inputs: Mapping[str, str | os.PathLike],
                  memo: HashMemo | None = None) -> dict:
    """inputs: name -> path (hashed now, through `memo` when given) or an already computed hash
    string prefixed 'sha:'."""
    hashes = {}
    for name, p in inputs.items():
        if isinstance(p, str) and p.startswith("sha:"):
            hashes[name] = p[4:]
        else:
            hashes[name] = memo.hash(p) if memo is not None else hash_path(p)
    return {
        "schema": MANIFEST_SCHEMA,
        "stage": stage,
        "params_hash": hash_params(params),
        "inputs": hashes,
        "ocra_version": ocra_version(),
    }


def read_manifest(artifact: str | os.PathLike) -> dict | None:
    artifact = Path(artifact)
    mpath = artifact / MANIFEST_NAME if artifact.is_dir() else artifact.with_name(
        artifact.name + "." + MANIFEST_NAME
    )
    try:
        return json.loads(mpath.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def is_fresh(artifact: str | os.PathLike, manifest: dict) -> bool:
    """True when the artifact exists and was made by the same stage, params and inputs."""
    old = read_manifest(artifact)
    keys = ("schema", "stage", "params_hash", "inputs")
    return old is not None and all(old.get(k) == manifest.get(k) for k in keys)


# ----------------------------------------------------------------------------- zarr


def _chunks_for(shape: tuple[int, ...], frame_axes: int) -> tuple[int, ...]:
    """One chunk per frame: axes before the last (ndim - frame_axes) ones are 1."""
    return tuple(1 if i < frame_axes else s for i, s in enumerate(shape))


def _shards_for(shape: tuple[int, ...], chunks: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    chunk_bytes = int(np.prod(chunks)) * itemsize
    per_shard = max(1, _SHARD_BYTES // max(chunk_bytes, 1))
    shards = list(chunks)
    # grow the shard along the frame axes, innermost frame axis first
    for i in reversed([i for i, c in enumerate(chunks) if c == 1 and shape[i] > 1]):
        take = min(shape[i], per_shard)
        shards[i] = take
        per_shard = max(1, per_shard // take)
    return tuple(shards)


def write_zarr(
    path: str | os.PathLike,
    arrays: Mapping[str, np.ndarray],
    attrs: Mapping[str, Any] | None = None,
    frame_axes: Mapping[str, int] | None = None,
    manifest: dict | None = None,
) -> Path:
    """Write arrays into one Zarr v3 group atomically.

    frame_axes[name]: how many leading axes index frames (default: ndim-2 for images, else 1).
    The manifest, if given, is written as manifest.json inside the group.
    """
    import zarr
    from zarr.codecs import BloscCodec

    path = Path(path)
    frame_axes = dict(frame_axes or {})
    with atomic_path(path) as tmp:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        for name, arr in arrays.items():
            arr = np.ascontiguousarray(arr)
            if arr.dtype == np.float64 and name not in frame_axes and arr.ndim > 3:
                pass  # keep what the caller gave; float64 only for small pose arrays in practice
            fa = frame_axes.get(name, max(arr.ndim - 2, 1) if arr.ndim >= 3 else 1)
            fa = min(fa, arr.ndim)
            chunks = _chunks_for(arr.shape, fa) if arr.size else arr.shape
            chunks = tuple(max(1, c) for c in chunks)
            shards = _shards_for(arr.shape, chunks, arr.dtype.itemsize) if arr.size else None
            a = group.create_array(
                name,
                shape=arr.shape,
                chunks=chunks,
                shards=shards,
                dtype=arr.dtype,
                compressors=BloscCodec(cname="zstd", clevel=1, shuffle="shuffle"),
            )
            if arr.size:
                a[...] = arr
        group.attrs.update(dict(attrs or {}))
        if manifest is not None:
            (tmp / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
    return path


def read_zarr(path: str | os.PathLike, names: list[str] | None = None) -> tuple[dict, dict]:
    """Read a group written by write_zarr: (arrays as numpy, attrs)."""
    import zarr

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: missing artifact (run the stage that makes it first)")
    group = _open_group_quietly(path)
    keys = names if names is not None else sorted(group.array_keys())
    out = {}
    for k in keys:
        if k not in group:
            raise KeyError(f"{path}: no array '{k}' (has {sorted(group.array_keys())})")
        out[k] = group[k][...]
    return out, dict(group.attrs)


def open_zarr(path: str | os.PathLike):
    """Open a group lazily (for frame-by-frame access to large arrays)."""
    import zarr

    if not Path(path).exists():
        raise FileNotFoundError(f"{path}: missing artifact")
    return _open_group_quietly(path)


def _open_group_quietly(path: str | os.PathLike):
    import zarr

    return zarr.open_group(str(path), mode="r")


# ----------------------------------------------------------------------------- parquet


def write_table(
    path: str | os.PathLike, columns: Mapping[str, Any], manifest: dict | None = None
) -> Path:
    """Write a Parquet table (zstd) atomically; the manifest goes beside it as <name>.manifest.json."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    table = pa.table({k: np.asarray(v) if not isinstance(v, list) else v for k, v in columns.items()})
    with atomic_path(path) as tmp:
        pq.write_table(table, str(tmp), compression="zstd")
    if manifest is not None:
        mpath = path.with_name(path.name + "." + MANIFEST_NAME)
        with atomic_path(mpath) as tmp:
            tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    return path


def read_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    if not Path(path).exists():
        raise FileNotFoundError(f"{path}: missing table")
    t = pq.read_table(str(path))
    return {name: t.column(name).to_numpy(zero_copy_only=False) for name in t.column_names}


def write_json_metrics(path: str | os.PathLike, metrics: Mapping[str, Any]) -> Path:
    """Metrics files (metrics/<stage>/<task>.json), atomically, keys sorted for stable diffs."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(metrics, indent=2, sort_keys=True, default=_jsonable) + "\n")
    return path
