"""Per-recording state for incremental runs: what was processed, from which inputs.

A recording is processed again only when its file content, its manifest row (with its segments
and events) or the effective configuration changed, or the code version did. The file content
hash is recomputed only when the file's size or modification time changed, so a re-run with
nothing changed reads no raw data at all.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from pipeline.files import open_regular

STATE_DIR = ("warehouse", "state")


@dataclass(frozen=True)
class Fingerprint:
    file_size: int
    file_mtime_ns: int
    content_hash: str
    manifest_hash: str
    config_hash: str
    code_version: str

    def same_inputs(self, other: "Fingerprint") -> bool:
        return (self.content_hash, self.manifest_hash, self.config_hash, self.code_version) == (
            other.content_hash, other.manifest_hash, other.config_hash, other.code_version)


def file_hash(path: Path, chunk: int = 1 << 22) -> str:
    """SHA-256 of a file's content (first 16 hex digits), read in 4 MiB chunks."""
    h = hashlib.sha256()
    with open_regular(path) as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()[:16]


def state_path(out_dir: Path, key: str) -> Path:
    return Path(out_dir).joinpath(*STATE_DIR, f"{key}.json")


def load_state(out_dir: Path, key: str) -> dict | None:
    path = state_path(out_dir, key)
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def save_state(out_dir: Path, key: str, state: dict) -> None:
    """Write a recording's state atomically (write then rename)."""
    path = state_path(out_dir, key)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(state, sort_keys=True, default=str))
    os.replace(tmp, path)


def fingerprint(path: Path, manifest_hash: str, config_hash: str, code_version: str,
                previous: dict | None, also: tuple[Path, ...] = ()) -> Fingerprint:
    """The inputs' fingerprint, reusing the previous content hash when size and mtime are unchanged.

    ``also``: further files the recording reads (a ``gyro_path``); their content is hashed every
    time and joined to the main file's hash."""
    st = path.stat()
    prev = (previous or {}).get("fingerprint") or {}
    if (not also and prev.get("file_size") == st.st_size and prev.get("file_mtime_ns") == st.st_mtime_ns
            and prev.get("content_hash")):
        content = prev["content_hash"]
    else:
        content = "+".join([file_hash(path)] + [file_hash(p) for p in also])
    return Fingerprint(st.st_size, st.st_mtime_ns, content, manifest_hash, config_hash, code_version)


def fingerprint_dict(fp: Fingerprint) -> dict:
    return asdict(fp)
