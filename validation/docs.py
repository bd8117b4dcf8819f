"""Where the committed reports are (the repository's docs/ folder, for notebooks that show them),
and which code made a report (`code_version`, the line each report carries under its command).

>>> from pathlib import Path
>>> import os
>>> os.environ["FVCELL_DOCS"] = "/nowhere"
>>> docs_folder("claims") == Path("/nowhere/claims")
True
>>> del os.environ["FVCELL_DOCS"]
"""
from __future__ import annotations

import os
from pathlib import Path


def docs_folder(sub: str = "") -> Path | None:
    """docs/`sub` of the repository: $FVCELL_DOCS if set (the test suite sets it); else the first
    docs/ found in the current folder, its parent (Jupyter runs a notebook in notebooks/) or beside
    the package (an editable install); None where there is none (an installed copy elsewhere)."""
    env = os.environ.get("FVCELL_DOCS")
    if env:
        return Path(env) / sub
    for base in (Path.cwd(), Path.cwd().parent, Path(__file__).resolve().parents[1]):
        if (base / "docs").is_dir():
            return base / "docs" / sub
    return None


CODE = ("fvcell", "validation", "pyproject.toml")   # what makes a report's numbers


def code_version() -> str:
    """"commit abc1234" of the checkout the code runs from (", with uncommitted changes" if its
    code differs: fvcell/, validation/ or pyproject.toml, not the reports a study is writing), the
    date (UTC); "code: not a git checkout" where there is none."""
    import subprocess
    import time

    root = Path(__file__).resolve().parents[1]
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *CODE], cwd=root,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return f"Code: not a git checkout; {when}."
    if head.returncode != 0:
        return f"Code: not a git checkout; {when}."
    return f"Code: commit {head.stdout.strip()}{', with uncommitted changes' if dirty.stdout.strip() else ''}; {when}."
