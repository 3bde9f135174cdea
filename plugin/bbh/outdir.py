"""Output folders a command owns: it writes only into a new or empty folder, or into one it marked
as its own on an earlier run (a marker file listing what it wrote), so that pointing it at a
folder of the user's files never overwrites or deletes them. `force` overrides the check."""
from __future__ import annotations

import json
from pathlib import Path


def _marker(out: Path, marker: str) -> Path:
    return out / marker


def owned_files(out: Path, marker: str) -> list[str] | None:
    """The files (relative paths) the marker says an earlier run wrote; None without a readable
    marker (absent, unreadable, not JSON, or without its list of files): such a folder is not ours."""
    m = _marker(out, marker)
    if not m.is_file():
        return None
    try:
        files = json.loads(m.read_text())["files"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(files, list):
        return None
    return [f for f in files if isinstance(f, str)]


def check_output_dir(out, marker: str, command: str, force: bool = False) -> Path:
    """Checks that `out` may be written, creating nothing; raises ValueError otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a folder")
    if out.is_dir() and not force and owned_files(out, marker) is None and any(out.iterdir()):
        raise ValueError(f"--out {out}: the folder is not empty and was not written by {command} (no readable "
                         f"{marker} marker in it); choose a new or empty folder, or pass --force to write into it "
                         "anyway")
    return out


def claim_output_dir(out, marker: str, command: str, force: bool = False) -> Path:
    """check_output_dir, then creates the folder if it is new."""
    out = check_output_dir(out, marker, command, force)
    out.mkdir(parents=True, exist_ok=True)
    return out


def remove_stale(out: Path, marker: str, keep: set[str], pattern: str) -> None:
    """Deletes files matching `pattern` that the previous run recorded and this run does not keep:
    never a file the marker does not list."""
    previous = owned_files(out, marker) or []
    for rel in previous:
        p = out / rel
        if rel not in keep and p.match(pattern) and p.is_file() and p.resolve().is_relative_to(out.resolve()):
            p.unlink()


def mark_output_dir(out: Path, marker: str, command: str, files: list[str]) -> None:
    """Records what this run wrote (relative paths)."""
    _marker(out, marker).write_text(json.dumps({"written_by": command, "files": sorted(set(files))}, indent=1) + "\n")
