"""Finished tasks kept in the output folder, keyed by everything their result depends on (the
caller's key: input files' hash, variant, settings, package version), so that a run after a crash
or Ctrl-C redoes only what is missing. One JSON file per task (bytes stored as base64); a file
that does not parse is a miss, never an error."""
from __future__ import annotations

import base64
import hashlib
import json
from pathlib import Path

CACHE_DIR = "cache"


def task_key(parts: dict) -> str:
    """A stable key from JSON-able parts."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:32]


def _encode(obj):
    if isinstance(obj, bytes):
        return {"__bytes__": base64.b64encode(obj).decode("ascii")}
    if isinstance(obj, dict):
        return {k: _encode(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_encode(v) for v in obj]
    return obj


def _decode(obj):
    if isinstance(obj, dict):
        if set(obj) == {"__bytes__"}:
            return base64.b64decode(obj["__bytes__"])
        return {k: _decode(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v) for v in obj]
    return obj


class TaskCache:
    def __init__(self, out: Path):
        self.folder = Path(out) / CACHE_DIR

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def get(self, key: str):
        p = self.path(key)
        try:
            return _decode(json.loads(p.read_text()))["result"]
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def put(self, key: str, result) -> str:
        """Stores a result (atomically); returns its path relative to the output folder."""
        self.folder.mkdir(parents=True, exist_ok=True)
        p = self.path(key)
        tmp = p.with_suffix(".tmp")
        tmp.write_text(json.dumps({"key": key, "result": _encode(result)}, allow_nan=True))
        tmp.replace(p)
        return f"{CACHE_DIR}/{p.name}"
