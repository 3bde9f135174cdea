"""Finished tasks kept in the output folder, keyed by everything their result depends on (the
caller's key: input files' hash, variant, settings, the code's fingerprint), so that a run after
a crash or Ctrl-C redoes only what is missing. One pickle per task, written by this package into
a folder it owns (the output folder's marker); a file that does not load is a miss, never an
error."""
from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path

CACHE_DIR = "cache"


def task_key(parts: dict) -> str:
    """A stable key from JSON-able parts."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:32]


class TaskCache:
    def __init__(self, out: Path):
        self.folder = Path(out) / CACHE_DIR

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.pickle"

    def get(self, key: str):
        try:
            with open(self.path(key), "rb") as f:
                entry = pickle.load(f)
            return entry["result"] if entry.get("key") == key else None
        except Exception:  # noqa: BLE001 - a truncated or foreign file is a miss
            return None

    def put(self, key: str, result) -> str:
        """Stores a result (atomically); returns its path relative to the output folder."""
        self.folder.mkdir(parents=True, exist_ok=True)
        p = self.path(key)
        tmp = p.with_suffix(".tmp")
        with open(tmp, "wb") as f:
            pickle.dump({"key": key, "result": result}, f, protocol=pickle.HIGHEST_PROTOCOL)
        tmp.replace(p)
        return f"{CACHE_DIR}/{p.name}"

    def files(self) -> list[str]:
        """The entries (relative to the output folder)."""
        return [f"{CACHE_DIR}/{p.name}" for p in sorted(self.folder.glob("*.pickle"))]
