"""Shareable skill libraries: one archive of record documents plus a manifest, read defensively.

Layout (zip, or tar.gz when the file name ends in .tar.gz / .tgz):

    manifest.json              {"kind": "skill_memory_archive", "records": [{id, path, sha256,
                                bytes}, ...], ...}
    skills/<record id>.json    one SkillRecord document each

`read_archive` trusts nothing in the file. It rejects, before anything is stored and naming
every reason: members outside that layout (absolute paths, `..`, backslashes, NUL bytes, any
other name), links and device files, encrypted or duplicated members, more than
`ArchiveLimits.max_members` members, a member or a total above the byte limits (checked on
the declared sizes and again while reading, so a lying header cannot inflate past them),
documents that are not UTF-8 JSON or do not validate as a `SkillRecord`, ids that do not match
the file name, and a manifest that does not list exactly the documents with their SHA-256.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import stat
import tarfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from mars_skills import __version__
from mars_skills.errors import MarsError
from mars_skills.memory.files import atomic_write_bytes
from mars_skills.memory.record import RECORD_ID_PATTERN, SkillRecord, now_iso

MANIFEST = "manifest.json"
SKILLS_DIR = "skills"
_MEMBER = re.compile(rf"{SKILLS_DIR}/({RECORD_ID_PATTERN[1:-1]})\.json")
MAX_PROBLEMS = 20


@dataclass(frozen=True)
class ArchiveLimits:
    """What an import accepts: archive file size, members, bytes per member and in total."""

    max_archive_bytes: int = 256 * 2**20
    max_members: int = 20_001
    max_member_bytes: int = 2**20
    max_total_bytes: int = 512 * 2**20


class ArchiveRejectedError(MarsError):
    """An archive that was not imported at all; `problems` names every reason found."""

    def __init__(self, path: Path, problems: list[str]) -> None:
        self.path, self.problems = path, problems
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        super().__init__(
            f"{path}: nothing imported: {problems[0]}{more}; "
            "export a clean library with `mars memory export`"
        )


class ManifestEntry(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    id: str = Field(pattern=RECORD_ID_PATTERN)
    path: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    bytes: int = Field(ge=0)


class Manifest(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    schema_version: Literal[1] = 1
    kind: Literal["skill_memory_archive"] = "skill_memory_archive"
    created_at: str = Field(default_factory=now_iso)
    created_by: str = f"mars-skills {__version__}"
    records: tuple[ManifestEntry, ...] = ()


def archive_format(path: Path) -> Literal["zip", "tar.gz"]:
    name = path.name.lower()
    return "tar.gz" if name.endswith((".tar.gz", ".tgz")) else "zip"


def write_archive(path: Path, records: tuple[SkillRecord, ...]) -> Manifest:
    """Write `records` and their manifest to `path` atomically (zip or tar.gz by suffix)."""
    docs = {f"{SKILLS_DIR}/{r.id}.json": r.to_json().encode("utf-8") for r in records}
    manifest = Manifest(
        records=tuple(
            ManifestEntry(
                id=r.id, path=p, sha256=hashlib.sha256(docs[p]).hexdigest(), bytes=len(docs[p])
            )
            for r, p in ((r, f"{SKILLS_DIR}/{r.id}.json") for r in records)
        )
    )
    members = {MANIFEST: (manifest.model_dump_json(indent=2) + "\n").encode("utf-8"), **docs}
    buf = io.BytesIO()
    if archive_format(path) == "zip":
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, data in members.items():
                zf.writestr(name, data)
    else:
        with tarfile.open(fileobj=buf, mode="w:gz") as tf:
            for name, data in members.items():
                info = tarfile.TarInfo(name)
                info.size, info.mode = len(data), 0o644
                tf.addfile(info, io.BytesIO(data))
    atomic_write_bytes(path, buf.getvalue())
    return manifest


def _name_problem(name: str) -> str | None:
    if "\x00" in name:
        return f"member {name!r}: NUL byte in its name"
    if name.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", name):
        return f"member {name!r}: absolute path"
    if "\\" in name:
        return f"member {name!r}: backslash in its name"
    if ".." in name.split("/"):
        return f"member {name!r}: path traversal ('..')"
    if name != MANIFEST and not _MEMBER.fullmatch(name):
        return f"member {name!r}: unexpected (an archive holds {MANIFEST} and skills/<id>.json)"
    return None


class _Reader:
    """Collects (name, bytes) of regular members within the limits, and problems."""

    def __init__(self, limits: ArchiveLimits) -> None:
        self.limits = limits
        self.members: dict[str, bytes] = {}
        self.problems: list[str] = []
        self.total = 0
        self.count = 0

    def admit(self, name: str, declared_bytes: int) -> bool:
        """Whether a regular member may be read; counts it against the limits."""
        self.count += 1
        if self.count > self.limits.max_members:
            self.problems.append(f"more than {self.limits.max_members} members")
            return False
        problem = _name_problem(name)
        if problem is None and name in self.members:
            problem = f"member {name!r}: listed twice"
        if problem is None and declared_bytes > self.limits.max_member_bytes:
            problem = (
                f"member {name!r}: {declared_bytes} bytes, more than the "
                f"{self.limits.max_member_bytes} allowed per document"
            )
        self.total += max(declared_bytes, 0)
        if problem is None and self.total > self.limits.max_total_bytes:
            problem = f"more than {self.limits.max_total_bytes} bytes in total"
        if problem is not None:
            self.problems.append(problem)
            return False
        return True

    def take(self, name: str, data: bytes) -> None:
        if len(data) > self.limits.max_member_bytes:
            self.problems.append(f"member {name!r}: larger than its header says")
            return
        self.members[name] = data

    @property
    def full(self) -> bool:
        return len(self.problems) >= MAX_PROBLEMS or self.count > self.limits.max_members


def _read_zip(path: Path, r: _Reader) -> None:
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if r.full:
                return
            mode = info.external_attr >> 16
            if info.is_dir():
                if info.filename.rstrip("/") != SKILLS_DIR:
                    r.problems.append(f"member {info.filename!r}: unexpected directory")
                continue
            if stat.S_ISLNK(mode):
                r.problems.append(f"member {info.filename!r}: symbolic link")
                continue
            if info.flag_bits & 0x1:
                r.problems.append(f"member {info.filename!r}: encrypted")
                continue
            if r.admit(info.filename, info.file_size):
                with zf.open(info) as f:
                    r.take(info.filename, f.read(r.limits.max_member_bytes + 1))


def _read_tar(path: Path, r: _Reader) -> None:
    with tarfile.open(path, mode="r:*") as tf:
        for m in tf:
            if r.full:
                return
            if m.isdir():
                if m.name.rstrip("/") != SKILLS_DIR:
                    r.problems.append(f"member {m.name!r}: unexpected directory")
                continue
            if m.issym() or m.islnk():
                r.problems.append(f"member {m.name!r}: link to {m.linkname!r}")
                continue
            if not m.isreg():
                r.problems.append(f"member {m.name!r}: not a regular file")
                continue
            if r.admit(m.name, m.size):
                f = tf.extractfile(m)
                if f is not None:
                    r.take(m.name, f.read(r.limits.max_member_bytes + 1))


def _document(name: str, data: bytes) -> SkillRecord | str:
    try:
        raw = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        return f"{name}: not UTF-8 text"
    except json.JSONDecodeError as e:
        return f"{name}: invalid JSON at line {e.lineno} column {e.colno}: {e.msg}"
    try:
        record = SkillRecord.model_validate(raw)
    except ValidationError as e:
        first = e.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "(document)"
        return f"{name}: not a skill record: {loc}: {first['msg']}"
    if name != f"{SKILLS_DIR}/{record.id}.json":
        return f"{name}: its id {record.id!r} does not match the file name"
    return record


def _check_manifest(r: _Reader, records: dict[str, SkillRecord]) -> None:
    data = r.members.get(MANIFEST)
    if data is None:
        r.problems.append(f"no {MANIFEST}")
        return
    try:
        manifest = Manifest.model_validate_json(data)
    except ValidationError as e:
        r.problems.append(f"{MANIFEST}: {e.errors()[0]['msg']}")
        return
    listed = {e.path: e for e in manifest.records}
    for name in sorted(records.keys() - listed.keys()):
        r.problems.append(f"{name}: not listed in {MANIFEST}")
    for name, entry in sorted(listed.items()):
        data = r.members.get(name)
        if data is None:
            r.problems.append(f"{MANIFEST} lists {name!r}, which the archive lacks")
        elif hashlib.sha256(data).hexdigest() != entry.sha256:
            r.problems.append(f"{name}: SHA-256 differs from {MANIFEST} (altered or damaged)")


def read_archive(path: Path, limits: ArchiveLimits = ArchiveLimits()) -> tuple[SkillRecord, ...]:
    """Every record of the archive at `path`, all validated; raise `ArchiveRejectedError` with
    every reason found if anything is wrong (see the module docstring)."""
    try:
        size = path.stat().st_size
    except OSError as e:
        raise ArchiveRejectedError(path, [f"cannot read: {e.strerror or e}"]) from None
    if size > limits.max_archive_bytes:
        raise ArchiveRejectedError(path, [f"{size} bytes, more than {limits.max_archive_bytes}"])
    r = _Reader(limits)
    try:
        if zipfile.is_zipfile(path):
            _read_zip(path, r)
        elif tarfile.is_tarfile(path):
            _read_tar(path, r)
        else:
            r.problems.append("neither a zip nor a tar archive")
    except (zipfile.BadZipFile, tarfile.TarError, EOFError, OSError, ValueError) as e:
        r.problems.append(f"damaged archive: {e}")
    records: dict[str, SkillRecord] = {}
    if not r.problems:
        for name, data in sorted(r.members.items()):
            if name == MANIFEST:
                continue
            doc = _document(name, data)
            if isinstance(doc, str):
                r.problems.append(doc)
            else:
                records[name] = doc
        _check_manifest(r, records)
    if r.problems:
        raise ArchiveRejectedError(path, r.problems[:MAX_PROBLEMS])
    return tuple(records[k] for k in sorted(records))
