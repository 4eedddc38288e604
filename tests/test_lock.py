"""requirements.lock pins every requirement pyproject.toml declares (dependencies and the dev
extras), each at a version its specifier accepts, with torch at the CPU build's 2.13.0."""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def _lock() -> dict[str, str]:
    pins = {}
    for n, line in enumerate((ROOT / "requirements.lock").read_text().splitlines(), 1):
        if not line or line.startswith("#"):
            continue
        name, sep, version = line.partition("==")
        assert sep and version and " " not in line, f"requirements.lock:{n}: expected name==version, got {line!r}"
        assert canonicalize_name(name) not in pins, f"requirements.lock:{n}: {name} pinned twice"
        pins[canonicalize_name(name)] = version
    return pins


def test_every_declared_requirement_is_pinned_at_an_accepted_version():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = _lock()
    for text in project["dependencies"] + project["optional-dependencies"]["dev"]:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is in pyproject.toml but not in requirements.lock: run `make lock`"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"requirements.lock pins {req.name}=={pins[name]}, outside pyproject's {req}: run `make lock`")


def test_torch_and_the_simulator_are_pinned_as_make_installs_them():
    pins = _lock()
    assert pins["torch"] == "2.13.0"  # the Makefile's CPU wheel; its +cpu build satisfies the pin
    assert "ocra" not in pins
    for name in ("mujoco", "numpy", "open3d", "opencv-python-headless", "dvc", "zarr"):
        assert name in pins, name
