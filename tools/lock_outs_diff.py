"""Which DVC outputs have the same md5 in two dvc.lock files (two machines, two runs).

    python tools/lock_outs_diff.py <(git show COMMIT:dvc.lock) dvc.lock

Prints the counts, every output whose md5 differs, and the outputs only one lock has; exits 1
when any shared output differs. docs/scale.md, "Reproducible bytes".
"""

from __future__ import annotations

import sys

import yaml


def outputs(lock_path: str) -> dict[str, str | None]:
    with open(lock_path) as f:
        stages = (yaml.safe_load(f) or {}).get("stages", {})
    return {o["path"]: o.get("md5") for stage in stages.values() for o in stage.get("outs", [])}


def main(first: str, second: str) -> int:
    a, b = outputs(first), outputs(second)
    shared = [p for p in a if p in b]
    differ = [p for p in shared if a[p] != b[p]]
    print(f"{len(shared) - len(differ)} of {len(shared)} shared outputs have the same md5")
    for p in differ:
        print(f"  differs: {p}")
    for name, only in ((first, [p for p in a if p not in b]), (second, [p for p in b if p not in a])):
        if only:
            print(f"only in {name}: {', '.join(only)}")
    return 1 if differ else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    raise SystemExit(main(sys.argv[1], sys.argv[2]))
