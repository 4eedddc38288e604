"""Safe loading of a `torch.export` program file (.pt2): check the archive, then torch.export.load.

A .pt2 written by torch.export.save is a zip: the graph as JSON, every weight as raw bytes
(with a JSON table of dtypes, shapes and strides), and a few version records. Loading
those runs no code. But torch.export.load also accepts entries it unpickles: tensor
subclasses and constants marked `use_pickle`, custom and opaque objects, the program's sample
inputs (torch.load with weights_only=True, falling back to weights_only=False when that
fails), and an older layout loaded the same way; torch.export.load has no weights_only
switch. So `check_program_archive` reads the zip first and refuses any file that holds
something other than what `freeze_program` writes (graph, raw tensors, version records,
empty sample inputs), naming the file and the entry. Then nothing in the file is unpickled.
The export's programs.json also records each file's sha256, which `load_program` checks first:
a truncated, corrupt or swapped file fails there, before the archive is opened.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import zipfile
from pathlib import Path

# what freeze_program writes, relative to the archive's root folder
_RECORDS = {"archive_format", "archive_version", "byteorder", ".data/version", ".data/serialization_id",
            "models/model.json", "data/sample_inputs/model.pt"}
_TABLES = {"data/weights/model_weights_config.json": "weight_", "data/constants/model_constants_config.json": "tensor_"}
_PAYLOAD = re.compile(r"data/(weights/weight|constants/tensor)_\d+")


def freeze_program(program) -> bytes:
    """An ExportedProgram -> the bytes of its .pt2, without what loading would unpickle or what
    ties it to this checkout: the sample inputs are dropped and so are the nodes' stack traces
    (source paths), which also makes the file the same for the same weights."""
    import torch

    program.example_inputs = None
    for module in program.graph_module.modules():
        if isinstance(module, torch.fx.GraphModule):
            for node in module.graph.nodes:
                node.meta.pop("stack_trace", None)
    buf = io.BytesIO()
    torch.export.save(program, buf)
    data = buf.getvalue()
    check_program_archive(data, "the program being saved")
    return data


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def check_program_archive(data: bytes, name: str) -> None:
    """Refuse a .pt2 whose loading would unpickle anything (see the module doc); `name` is the
    file, for the message."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        names = zf.namelist()
    except zipfile.BadZipFile as e:
        raise ValueError(f"{name}: not a torch.export program archive ({e})") from None
    roots = {n.split("/", 1)[0] for n in names}
    if len(roots) != 1 or not names:
        raise ValueError(f"{name}: not a torch.export program archive (entries under {sorted(roots)[:3]})")
    root = roots.pop() + "/"
    for n in names:
        rel = n[len(root):]
        if rel not in _RECORDS and rel not in _TABLES and not _PAYLOAD.fullmatch(rel):
            raise ValueError(f"{name}: unexpected entry {rel!r}; only graph, raw tensors and version "
                             "records are loaded (nothing that would be unpickled)")
    sample = root + "data/sample_inputs/model.pt"
    if sample in names and zf.getinfo(sample).file_size:
        raise ValueError(f"{name}: carries pickled sample inputs; refused (re-export the policy)")
    for table, prefix in _TABLES.items():
        if root + table not in names:
            continue
        try:
            entries = json.loads(zf.read(root + table))["config"]
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{name}: unreadable {table} ({e})") from None
        for fqn, meta in entries.items():
            if meta.get("use_pickle") or not str(meta.get("path_name", "")).startswith(prefix):
                raise ValueError(f"{name}: entry {fqn!r} in {table} is pickled or not a plain tensor; refused")


def input_shapes(program) -> list[list]:
    """The shapes of a program's inputs in call order, a free dimension as "B"."""
    nodes = {n.name: n for n in program.graph.nodes if n.op == "placeholder"}
    return [[d if isinstance(d, int) else "B" for d in nodes[name].meta["val"].shape]
            for name in program.graph_signature.user_inputs]


def load_program(path: Path, expect_sha256: str | None = None, expect_inputs: list[list] | None = None):
    """A checked .pt2 file -> its callable module (torch.export.load(...).module()); with
    `expect_inputs`, its input shapes must be those (the right program in the right place)."""
    import torch

    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing frozen program (re-run the export stage)")
    data = path.read_bytes()
    if expect_sha256 is not None and sha256(data) != expect_sha256:
        raise ValueError(f"{path}: corrupt or replaced (sha256 differs from programs.json); re-run the export stage")
    check_program_archive(data, str(path))
    try:
        program = torch.export.load(io.BytesIO(data))
    except Exception as e:  # torch raises several types for a file it cannot deserialise
        raise ValueError(f"{path}: torch {torch.__version__} cannot load this program "
                         f"({type(e).__name__}: {str(e)[:200]}); re-export it with this torch") from None
    if expect_inputs is not None and input_shapes(program) != [list(s) for s in expect_inputs]:
        raise ValueError(f"{path}: its inputs {input_shapes(program)} are not the expected {expect_inputs}")
    return program.module()
