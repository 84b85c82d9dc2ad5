"""Reading the memory directory: every document parsed once, re-read only when it changed.

A full scan lists `<root>/*.json` (dot files skipped) with one `lstat` each and compares
(name, inode, size, mtime, mode) with the previous one: a changed file is parsed again, and
`version` counts the changes so that anything derived from the records (the retrieval
index) knows when to rebuild. Every atomic replace makes a new inode, so a rewrite is noticed
even within one mtime tick; an edit in place (same inode) by its mtime or size.

Between full scans, `scan()` looks at the directory's own inode and mtime only (one `stat`
instead of one per document — 10,000 `lstat`s cost ~25 ms, more on a busy machine): any
create, delete or rename in it — which is every write of the store — changes them. The cache
is trusted that way only when the directory had not changed for `RACY_S` before the last full
scan began (so no change can share its timestamp tick, whatever the file system's clock
granularity), and for at most `recheck_s` (default 1 s), after which a full scan notices
edits made in place by other programs. `scan(full=True)` always scans in full; the store
does so for every write.

A file that is not a usable record — a link, not a regular file, over 1 MiB, not JSON, not
a valid `SkillRecord`, or named other than `<its id>.json` — becomes an `InvalidEntry` with
its path and the reason, and is left where it is.
"""

from __future__ import annotations

import os
import stat
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from pydantic import ValidationError

from mars_skills.memory.record import SkillRecord

MAX_DOCUMENT_BYTES = 2**20
RECHECK_S = 1.0
RACY_S = 1.0
_StatKey = tuple[int, int, int, int]  # inode, size, mtime_ns, mode


@dataclass(frozen=True)
class InvalidEntry:
    """A file in the memory directory that is not a usable record: where, and why."""

    path: Path
    reason: str


class Listing(NamedTuple):
    """Valid records (sorted by id) and invalid entries (sorted by path)."""

    records: tuple[SkillRecord, ...]
    invalid: tuple[InvalidEntry, ...]


def _validation_reason(e: ValidationError) -> str:
    errors = e.errors()
    first = errors[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(document)"
    more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"not a skill record: {loc}: {first['msg']}{more}"


def parse_document(path: Path, mode: int) -> SkillRecord | InvalidEntry:
    """The record in file `path` (whose `lstat` mode is `mode`), or why it is not one."""
    if stat.S_ISLNK(mode):
        return InvalidEntry(path, "a symbolic link; records must be regular files (skipped)")
    if not stat.S_ISREG(mode):
        return InvalidEntry(path, "not a regular file (skipped)")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        with os.fdopen(fd, "rb") as f:
            data = f.read(MAX_DOCUMENT_BYTES + 1)
    except OSError as e:
        return InvalidEntry(path, f"cannot read: {e.strerror or e}")
    if len(data) > MAX_DOCUMENT_BYTES:
        return InvalidEntry(path, f"larger than {MAX_DOCUMENT_BYTES} bytes (skipped)")
    try:
        record = SkillRecord.model_validate_json(data)
    except ValidationError as e:
        if any(err["type"] == "json_invalid" for err in e.errors()):
            msg = e.errors()[0]["msg"]
            return InvalidEntry(path, f"{msg}; fix or remove the file (it is skipped)")
        return InvalidEntry(path, _validation_reason(e) + "; fix or remove the file")
    if path.name != f"{record.id}.json":
        return InvalidEntry(path, f"file name does not match its id; rename it to {record.id}.json")
    return record


def read_document(path: Path) -> SkillRecord | InvalidEntry | None:
    """The document at `path` as it is on disk now (no cache); None if there is none."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    return parse_document(path, mode)


class DirectoryReader:
    """Cached listing of one memory directory (not thread-safe: the store serialises it)."""

    def __init__(self, root: Path, recheck_s: float = RECHECK_S) -> None:
        self.root = root
        self.recheck_s = recheck_s
        self.version = 0
        self._parsed: dict[str, tuple[_StatKey, SkillRecord | InvalidEntry]] = {}
        self._signature: list[tuple[str, _StatKey]] | None = None
        self._listing = Listing((), ())
        self.full_scans = 0
        self._dir_key: tuple[int, int] | None = None
        self._trusted_until = 0.0  # time.monotonic()

    def _directory_key(self) -> tuple[int, int] | None:
        try:
            st = os.stat(self.root)
        except FileNotFoundError:
            return None
        return (st.st_ino, st.st_mtime_ns)

    def invalidate(self) -> None:
        """Make the next `scan` a full one (after a write through this process)."""
        self._trusted_until = 0.0

    def _entries(self) -> list[tuple[str, _StatKey]]:
        entries: list[tuple[str, _StatKey]] = []
        try:
            it = os.scandir(self.root)
        except FileNotFoundError:
            return entries
        with it:
            for e in it:
                if e.name.startswith(".") or not e.name.endswith(".json"):
                    continue
                try:
                    st = e.stat(follow_symlinks=False)
                except FileNotFoundError:
                    continue
                entries.append((e.name, (st.st_ino, st.st_size, st.st_mtime_ns, st.st_mode)))
        return entries

    def scan(self, full: bool = False) -> Listing:
        """The current listing (see the module docstring)."""
        if (
            not full
            and time.monotonic() < self._trusted_until
            and self._directory_key() == self._dir_key
        ):
            return self._listing
        self.full_scans += 1
        started_ns, started = time.time_ns(), time.monotonic()
        dir_key = self._directory_key()  # before listing: a change during it shows up later
        entries = self._entries()
        # Directory order is stable while nothing changes, so the comparison needs no sort
        # (a mere reordering costs one rebuild of the listing, not a re-read).
        self._dir_key = dir_key
        settled = dir_key is not None and started_ns - dir_key[1] > RACY_S * 1e9
        self._trusted_until = started + self.recheck_s if settled else 0.0
        if entries == self._signature:
            return self._listing
        parsed: dict[str, tuple[_StatKey, SkillRecord | InvalidEntry]] = {}
        for name, key in sorted(entries):
            cached = self._parsed.get(name)
            if cached is not None and cached[0] == key:
                parsed[name] = cached
            else:
                parsed[name] = (key, parse_document(self.root / name, key[3]))
        self._parsed, self._signature = parsed, entries
        items = [item for _, item in parsed.values()]
        self._listing = Listing(
            tuple(i for i in items if isinstance(i, SkillRecord)),
            tuple(i for i in items if isinstance(i, InvalidEntry)),
        )
        self.version += 1
        return self._listing
