"""Content-addressed artifact cache.

An artifact is a folder ``<root>/<stage>/<key>/`` holding the stage's files and a
``manifest.json`` with the SHA-256 of every file. The key hashes the stage's config, its
upstream keys, the content of its input files and its code version, so any change re-runs
exactly what depends on it. A stage builds into ``<root>/<stage>/.partial-<key>/`` and the
folder is renamed into place only after its manifest is written: an entry is either complete
and verified, or absent. A stage may resume from what its partial folder already holds.

Concurrent runs: building an entry holds an exclusive lock on ``<root>/<stage>/.lock-<key>``
(``fcntl.flock``, released by the kernel when a process dies). A second run that needs the
same entry waits for it and then reuses it; the partial folder is only ever touched under the
lock, so a resumed build never meets another process's files.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

MANIFEST = "manifest.json"


def file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    """SHA-256 hex digest of a file's content (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def cache_key(stage: str, config: dict, upstream: dict[str, str], code_version: str,
              inputs: dict[str, str] | None = None) -> str:
    """Hex key of one artifact: hash of the stage's config, upstream keys, inputs and code."""
    blob = json.dumps({"stage": stage, "config": config, "upstream": upstream,
                       "code": code_version, "inputs": inputs or {}},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


@dataclass
class Entry:
    stage: str
    key: str
    path: Path
    manifest: dict


class Cache:
    """The artifact store under ``root``."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def final_dir(self, stage: str, key: str) -> Path:
        """Folder of a committed entry: ``root/<stage>/<key>``."""
        return self.root / stage / key

    def partial_dir(self, stage: str, key: str) -> Path:
        """Folder an entry is built in before its commit: ``root/<stage>/.partial-<key>``."""
        return self.root / stage / f".partial-{key}"

    def verify(self, stage: str, key: str, required: tuple[str, ...] = ()) -> tuple[bool, str]:
        """(ok, reason): is the entry present, complete (every ``required`` file in its
        manifest) and unchanged byte for byte?"""
        d = self.final_dir(stage, key)
        mpath = d / MANIFEST
        if not d.is_dir():
            return False, "absent"
        try:
            manifest = json.loads(mpath.read_text())
        except (OSError, json.JSONDecodeError):
            return False, "manifest missing or unreadable"
        listed = manifest.get("files", {})
        for rel in required:
            if rel not in listed:
                return False, f"{rel} not in its manifest"
        for rel, digest in listed.items():
            f = d / rel
            if not f.is_file():
                return False, f"{rel} missing"
            if file_sha256(f) != digest:
                return False, f"{rel} checksum mismatch"
        return True, "ok"

    def get(self, stage: str, key: str, required: tuple[str, ...] = (),
            notice: Callable[[str], None] = lambda msg: None) -> Entry | None:
        """The verified entry, or None; a corrupt entry is removed (with a ``notice`` naming
        it and why) so that it is rebuilt."""
        ok, reason = self.verify(stage, key, required)
        d = self.final_dir(stage, key)
        if not ok:
            if d.exists():
                notice(f"{stage}: cache entry {d} is corrupt ({reason}); rebuilding it")
                shutil.rmtree(d)
            return None
        return Entry(stage, key, d, json.loads((d / MANIFEST).read_text()))

    @contextmanager
    def lock(self, stage: str, key: str,
             notice: Callable[[str], None] = lambda msg: None) -> Iterator[None]:
        """Hold the exclusive build lock of an entry; ``notice`` says so when it must wait."""
        path = self.root / stage / f".lock-{key}"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                notice(f"{stage}: another run is building {key}; waiting for it")
                fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def begin(self, stage: str, key: str, resume: bool) -> Path:
        """The partial folder to build in (call under :meth:`lock`); emptied unless the stage
        can resume from it."""
        p = self.partial_dir(stage, key)
        if p.exists() and not resume:
            shutil.rmtree(p)
        p.mkdir(parents=True, exist_ok=True)
        return p

    def commit(self, stage: str, key: str, meta: dict) -> Entry:
        """Checksum every file of the partial folder, write the manifest, rename into place."""
        p = self.partial_dir(stage, key)
        files = {str(f.relative_to(p)): file_sha256(f)
                 for f in sorted(p.rglob("*")) if f.is_file() and f.name != MANIFEST}
        manifest = {"stage": stage, "key": key, "created_unix": time.time(),
                    "files": files, **meta}
        tmp = p / (MANIFEST + ".tmp")
        tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True, default=str))
        os.replace(tmp, p / MANIFEST)
        final = self.final_dir(stage, key)
        if final.exists():
            shutil.rmtree(final)
        os.replace(p, final)
        return Entry(stage, key, final, manifest)
