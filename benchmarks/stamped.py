"""Write a benchmark's numbers to JSON with the code version that produced them (`validation.docs.
code_version`: the commit, and whether the tree had uncommitted changes); not a test."""
from __future__ import annotations

import json
from pathlib import Path


def write_json(out: dict, path: Path) -> None:
    """`out` plus its "commit" (omitted when run from a tree without the validation package) to `path`."""
    try:
        from validation.docs import code_version
        out = {**out, "commit": code_version()}
    except Exception:   # run from a tree without the validation package
        pass
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
