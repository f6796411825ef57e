"""Per-recording state for incremental runs: what was processed, from which inputs.

A recording is processed again only when its file content, its manifest row (with its segments
and events) or the effective configuration changed, or the code version did. The file content
hash is recomputed only when the file's size, modification time, status-change time or inode
changed, so a re-run with nothing changed reads no raw data at all. (Size and mtime alone are
not enough: `cp -p`, `rsync -a`, `tar x` and loggers that stamp a file with its recording time
restore the mtime of new content; no tool but the kernel sets the ctime.)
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
    file_ctime_ns: int = 0
    file_inode: int = 0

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
    """The inputs' fingerprint, reusing the previous content hash when the file's size, mtime,
    ctime and inode are all unchanged.

    ``also``: further files the recording reads (a ``gyro_path``); their content is hashed every
    time and joined to the main file's hash."""
    st = path.stat()
    prev = (previous or {}).get("fingerprint") or {}
    same_file = (prev.get("file_size"), prev.get("file_mtime_ns"), prev.get("file_ctime_ns"), prev.get("file_inode")) \
        == (st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
    if not also and same_file and prev.get("content_hash"):
        content = prev["content_hash"]
    else:
        content = "+".join([file_hash(path)] + [file_hash(p) for p in also])
    return Fingerprint(st.st_size, st.st_mtime_ns, content, manifest_hash, config_hash, code_version,
                       st.st_ctime_ns, st.st_ino)


def fingerprint_dict(fp: Fingerprint) -> dict:
    return asdict(fp)
