"""The skill memory on disk: documents, write semantics, crashes, parallel writers, sharing."""

from __future__ import annotations

import io
import json
import multiprocessing
import os
import random
import signal
import subprocess
import sys
import tarfile
import textwrap
import time
import zipfile
from pathlib import Path

import pytest

from mars_skills.errors import UnknownNameError
from mars_skills.memory import (
    ArchiveLimits,
    ArchiveRejectedError,
    MemoryStoreError,
    ObjectDescriptor,
    SkillMemory,
    SkillRecord,
    default_memory_dir,
    record_id,
    slug,
)
from mars_skills.memory.files import StoreLock, StoreLockedError
from mars_skills.memory.record import is_record_id
from mars_skills.skill import Skill, SkillFileError, load_document

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "skills"


def example_skills() -> list[Skill]:
    """Every skill in examples/skills (plan steps included; other documents skipped)."""
    out: list[Skill] = []
    for f in sorted(EXAMPLES.rglob("*.json")):
        try:
            doc = load_document(f)
        except SkillFileError:
            continue
        out.extend([doc] if isinstance(doc, Skill) else list(doc.steps))
    unique = {record_id(s): s for s in out}
    return list(unique.values())


@pytest.fixture(scope="module")
def skills() -> list[Skill]:
    found = example_skills()
    assert len(found) >= 3, "examples/skills should hold at least three skills"
    return found


def shifted(skill: Skill, dz_m: float, **changes: object) -> Skill:
    """`skill` with every waypoint moved by `dz_m` along z (and other top-level changes)."""
    doc = skill.model_dump(mode="json")
    for wp in doc["controller"]["inputs"]["waypoints"]:
        wp["offset_m"][2] += dz_m
    doc.update(changes)
    return Skill.model_validate(doc)


def documents(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.suffix == ".json" and not p.name.startswith("."))


# ----------------------------------------------------------------------------- documents
def test_record_round_trips_through_its_file(tmp_path, skills):
    mem = SkillMemory(tmp_path)
    target = ObjectDescriptor(label="cube", extents_m=(0.05, 0.05, 0.05), top="closed")
    record, created = mem.add(skills[0], descriptor=target, success=True, embodiment="ur10")
    assert created
    path = tmp_path / f"{record.id}.json"
    text = path.read_text(encoding="utf-8")
    assert SkillRecord.model_validate_json(text) == record == mem.get(record.id)
    data = json.loads(text)
    assert data["schema_version"] == 1 and data["kind"] == "skill_record"
    assert data["skill"]["name"] == skills[0].name
    assert data["stats"]["attempts"] == 1 and data["stats"]["embodiments"] == ["ur10"]
    assert data["target"] == {
        "label": "cube",
        "caption": "",
        "extents_m": [0.05, 0.05, 0.05],
        "top": "closed",
        "articulation": None,
    }
    assert SkillRecord.model_validate_json(record.to_json()) == record


def test_record_id_is_stable_and_ignores_provenance(skills):
    s = skills[0]
    later = s.model_copy(update={"provenance": s.provenance.model_copy(update={"task": "x"})})
    assert record_id(s) == record_id(later)
    assert record_id(s) != record_id(shifted(s, 0.01))
    assert is_record_id(record_id(s))


def test_same_skill_written_again_updates_statistics(tmp_path, skills):
    mem = SkillMemory(tmp_path)
    first, created = mem.add(skills[0], success=True)
    assert created
    again, created = mem.add(skills[0], success=False)
    assert not created and again.id == first.id
    # the same behaviour in other words and within tolerance (0.2 mm) is the same skill
    reworded = shifted(skills[0], 0.0002, name="another_name", description="other words")
    third, created = mem.add(reworded, success=True, embodiment="rebel")
    assert not created and third.id == first.id
    assert (third.stats.attempts, third.stats.successes) == (3, 2)
    assert third.stats.embodiments == ("rebel",)
    assert len(documents(tmp_path)) == 1


def test_refined_variant_is_stored_with_a_link_to_its_parent(tmp_path, skills):
    mem = SkillMemory(tmp_path)
    parent, _ = mem.add(skills[0], success=False)
    refined = shifted(skills[0], 0.02)
    refined = refined.model_copy(
        update={"provenance": refined.provenance.model_copy(update={"parent": skills[0].name})}
    )
    child, created = mem.add(refined, success=True)
    assert created and child.parent_id == parent.id and child.id != parent.id
    explicit, _ = mem.add(shifted(skills[0], 0.04), success=True, parent_id=child.id)
    assert explicit.parent_id == child.id
    assert len(mem.list().records) == 3
    with pytest.raises(UnknownNameError, match="skill record"):
        mem.add(shifted(skills[0], 0.06), success=True, parent_id="nope-0123456789ab")


def test_record_outcome_and_remove(tmp_path, skills):
    mem = SkillMemory(tmp_path)
    r, _ = mem.add(skills[0], success=True)
    r = mem.record_outcome(r.id, success=False, embodiment="ur10e")
    assert (r.stats.attempts, r.stats.successes) == (2, 1)
    assert mem.get(r.id).stats == r.stats
    assert mem.remove(r.id) == tmp_path / f"{r.id}.json"
    assert mem.list().records == ()
    with pytest.raises(UnknownNameError):
        mem.get(r.id)
    with pytest.raises(UnknownNameError):
        mem.record_outcome(r.id, success=True)


def test_corrupt_and_schema_invalid_documents_are_reported_and_kept(tmp_path, skills):
    mem = SkillMemory(tmp_path)
    good, _ = mem.add(skills[0], success=True)
    corrupt = tmp_path / "corrupt-0123456789ab.json"
    corrupt.write_text('{"schema_version": 1, "kind": "skill_rec', encoding="utf-8")
    schema = tmp_path / "schema-0123456789ab.json"
    doc = json.loads(good.to_json())
    doc["stats"]["attempts"] = -3
    schema.write_text(json.dumps(doc), encoding="utf-8")
    renamed = tmp_path / "renamed-0123456789ab.json"
    renamed.write_text(good.to_json(), encoding="utf-8")
    link = tmp_path / "link-0123456789ab.json"
    link.symlink_to(tmp_path / f"{good.id}.json")

    records, invalid = mem.list()
    assert [r.id for r in records] == [good.id]
    reasons = {e.path: e.reason for e in invalid}
    assert set(reasons) == {corrupt, schema, renamed, link}
    assert "JSON" in reasons[corrupt] or "EOF" in reasons[corrupt]
    assert "stats.attempts" in reasons[schema]
    assert f"rename it to {good.id}.json" in reasons[renamed]
    assert "symbolic link" in reasons[link]
    for p in (corrupt, schema, renamed, link):
        assert os.path.lexists(p), "invalid documents must never be deleted"
    # the store keeps working around them
    assert mem.record_outcome(good.id, success=True).stats.attempts == 2
    assert mem.add(shifted(skills[0], 0.05), success=True)[1]


def test_a_skill_edited_on_disk_is_reported_with_the_fix(tmp_path, skills):
    mem = SkillMemory(tmp_path)
    r, _ = mem.add(skills[0], success=True)
    path = tmp_path / f"{r.id}.json"
    doc = json.loads(path.read_text(encoding="utf-8"))
    doc["skill"]["timeout_s"] = 33.0
    path.write_text(json.dumps(doc), encoding="utf-8")
    (entry,) = mem.list().invalid
    edited = skills[0].model_copy(update={"timeout_s": 33.0})
    assert entry.path == path and f"needs the id {record_id(edited)!r}" in entry.reason
    assert path.exists()


def test_names_cannot_escape_the_store(tmp_path, skills):
    root = tmp_path / "memory"
    mem = SkillMemory(root)
    hostile = [
        "../../etc/passwd",
        "/etc/passwd",
        "a\x00b",
        "..",
        "Tasse greifen — 杯子 ☕",
        "C:\\x",
    ]
    for i, name in enumerate(hostile):
        record, _ = mem.add(shifted(skills[0], 0.01 * i, name=name), success=True)
        path = root / f"{record.id}.json"
        assert path.resolve().parent == root.resolve() and path.exists()
        assert is_record_id(record.id) and "/" not in record.id and "\x00" not in record.id
    assert sorted(p.name for p in tmp_path.iterdir()) == ["memory"]
    assert slug("x" * 10_000) == "x" * 48 and slug("../..") == "skill"
    assert slug("Tasse greifen — 杯子") == "tasse_greifen"
    with pytest.raises(ValueError):  # the skill schema caps names at 120 characters
        shifted(skills[0], 0.0, name="x" * 10_000)
    # a 10,000-character name in a document on disk is reported, not used as a path
    doc = json.loads(mem.list().records[0].to_json())
    doc["skill"]["name"] = "y" * 10_000
    (root / "long-0123456789ab.json").write_text(json.dumps(doc), encoding="utf-8")
    assert any("skill.name" in e.reason for e in mem.list().invalid)
    for bad in ("../x", "/etc/passwd", "a/b", "x\x00", "", "x" * 10_000):
        with pytest.raises(UnknownNameError):
            mem.get(bad)
        with pytest.raises(UnknownNameError):
            mem.remove(bad)


def test_default_location_and_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("MARS_MEMORY", str(tmp_path / "m"))
    assert default_memory_dir() == tmp_path / "m"
    monkeypatch.delenv("MARS_MEMORY")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    if sys.platform.startswith("linux"):
        assert default_memory_dir() == tmp_path / "data" / "mars-skills" / "memory"
        monkeypatch.setenv("XDG_DATA_HOME", "relative/ignored")
        expected = Path.home() / ".local" / "share" / "mars-skills" / "memory"
        assert default_memory_dir() == expected


def test_a_file_is_not_a_memory_directory(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(MemoryStoreError, match="is a file"):
        SkillMemory(f)


def test_lock_times_out_with_a_clear_message(tmp_path, skills):
    mem = SkillMemory(tmp_path, lock_timeout_s=0.2)
    with StoreLock(tmp_path), pytest.raises(StoreLockedError, match="locked by another"):
        mem.add(skills[0], success=True)
    assert mem.add(skills[0], success=True)[1]


# ----------------------------------------------------------------------------- crashes
WRITER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from mars_skills.memory import SkillMemory
    from mars_skills.skill import Skill

    root, base = Path(sys.argv[1]), Skill.model_validate_json(Path(sys.argv[2]).read_text())
    mem = SkillMemory(root)
    ids = [r.id for r in mem.list().records]
    print("ready", flush=True)
    i = 0
    while True:
        mem.record_outcome(ids[i % len(ids)], success=i % 2 == 0)
        if i % 5 == 0:
            doc = base.model_dump(mode="json")
            doc["controller"]["inputs"]["waypoints"][0]["offset_m"][0] += 0.01 * (i + 10)
            mem.add(Skill.model_validate(doc), success=True)
        i += 1
    """
)


def test_killed_writer_leaves_every_document_fully_old_or_fully_new(tmp_path, skills):
    root = tmp_path / "memory"
    mem = SkillMemory(root)
    big = skills[0].model_copy(update={"description": "long text " * 20_000})  # ~200 kB
    for j in range(4):
        mem.add(shifted(big, 0.01 * j), success=True)
    (tmp_path / "base.json").write_text(big.to_json(), encoding="utf-8")
    (tmp_path / "writer.py").write_text(WRITER, encoding="utf-8")
    rng = random.Random(5)
    for _ in range(6):
        proc = subprocess.Popen(
            [sys.executable, str(tmp_path / "writer.py"), str(root), str(tmp_path / "base.json")],
            stdout=subprocess.PIPE,
        )
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
        time.sleep(rng.uniform(0.05, 0.4))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        records, invalid = SkillMemory(root).list()
        assert invalid == (), invalid
        for p in documents(root):  # every document parses and validates in full
            SkillRecord.model_validate_json(p.read_bytes())
        assert len(records) >= 4
    attempts = sum(r.stats.attempts for r in SkillMemory(root).list().records)
    assert attempts > 4 + 6, "the writer should have written between kills"
    SkillMemory(root).add(skills[0], success=True)  # the next writer sweeps leftover temp files
    assert not [p for p in root.iterdir() if p.name.startswith(".tmp-")]


# ----------------------------------------------------------------------------- parallel
N_PROCESSES, N_ROUNDS, N_SHARED = 8, 12, 3


def _parallel_worker(args: tuple[str, int, str]) -> None:
    root, worker, base_json = args
    base = Skill.model_validate_json(base_json)
    mem = SkillMemory(Path(root))
    for k in range(N_ROUNDS):
        mem.add(shifted(base, 0.01 * (k % N_SHARED)), success=(worker + k) % 3 == 0)
        own, _ = mem.add(shifted(base, 1.0 + 0.05 * worker), success=True)
        mem.record_outcome(own.id, success=False)


def test_eight_processes_lose_nothing_and_corrupt_nothing(tmp_path, skills):
    root = tmp_path / "memory"
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(N_PROCESSES) as pool:
        jobs = [(str(root), w, skills[0].to_json()) for w in range(N_PROCESSES)]
        pool.map(_parallel_worker, jobs)
    records, invalid = SkillMemory(root).list()
    assert invalid == ()
    assert len(records) == N_SHARED + N_PROCESSES
    by_id = {r.id: r for r in records}
    expected_successes = [0] * N_SHARED
    for w in range(N_PROCESSES):
        for k in range(N_ROUNDS):
            expected_successes[k % N_SHARED] += (w + k) % 3 == 0
    for j in range(N_SHARED):
        r = by_id[record_id(shifted(skills[0], 0.01 * j))]
        assert r.stats.attempts == N_PROCESSES * N_ROUNDS // N_SHARED
        assert r.stats.successes == expected_successes[j]
    for w in range(N_PROCESSES):
        r = by_id[record_id(shifted(skills[0], 1.0 + 0.05 * w))]
        assert (r.stats.attempts, r.stats.successes) == (2 * N_ROUNDS, N_ROUNDS)
    assert sum(r.stats.attempts for r in records) == 3 * N_PROCESSES * N_ROUNDS


# ----------------------------------------------------------------------------- sharing
@pytest.mark.parametrize("name", ["library.zip", "library.tar.gz"])
def test_export_import_round_trip_and_merge(tmp_path, skills, name):
    src = SkillMemory(tmp_path / "a")
    for j, s in enumerate(skills):
        src.add(s, success=j % 2 == 0, embodiment="ur10")
    src.record_outcome(record_id(skills[0]), success=True)
    archive = tmp_path / name
    report = src.export(archive)
    assert report.exported == len(skills) and archive.exists()

    dst = SkillMemory(tmp_path / "b")
    imported = dst.import_(archive)
    assert set(imported.added) == {r.id for r in src.list().records}
    assert dst.list().records == src.list().records
    again = dst.import_(archive)
    assert again.added == () and again.updated == () and len(again.unchanged) == len(skills)

    third = SkillMemory(tmp_path / "c")
    local, _ = third.add(skills[0], success=False)  # 1 attempt here, 2 in the archive
    merged = third.import_(archive)
    assert local.id in merged.updated
    assert third.get(local.id).stats.attempts == 2


def _zip(path: Path, members: dict[str, bytes], symlink: str | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for n, data in members.items():
            zf.writestr(n, data)
        if symlink is not None:
            info = zipfile.ZipInfo(symlink)
            info.external_attr = (0o120777 << 16) | 0
            zf.writestr(info, "/etc/passwd")
    return path


def _tar(path: Path, members: dict[str, bytes], symlink: str | None = None) -> Path:
    with tarfile.open(path, "w:gz") as tf:
        for n, data in members.items():
            info = tarfile.TarInfo(n)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
        if symlink is not None:
            info = tarfile.TarInfo(symlink)
            info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
            tf.addfile(info)
    return path


def _clean_members(tmp_path: Path, skills: list[Skill]) -> dict[str, bytes]:
    src = SkillMemory(tmp_path / "src")
    src.add(skills[1], success=True)
    src.export(tmp_path / "clean.zip")
    with zipfile.ZipFile(tmp_path / "clean.zip") as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def test_hostile_archives_store_nothing_and_say_why(tmp_path, skills):
    mem = SkillMemory(tmp_path / "memory")
    mem.add(skills[0], success=True)
    before = {p.name: p.read_bytes() for p in documents(tmp_path / "memory")}
    clean = _clean_members(tmp_path, skills)
    doc_name = next(n for n in clean if n.startswith("skills/"))
    bad_json = {**clean, doc_name: b'{"schema_version": 1, "kind": '}
    bad_schema = dict(clean)
    d = json.loads(clean[doc_name])
    d["stats"]["successes"] = 99
    bad_schema[doc_name] = json.dumps(d).encode()
    many = {**clean, **{f"skills/x{i}-0123456789ab.json": b"{}" for i in range(5)}}
    cases = [
        (_zip(tmp_path / "t1.zip", {**clean, "../evil.json": b"{}"}), "path traversal"),
        (_tar(tmp_path / "t2.tgz", {**clean, "skills/../../evil.json": b"{}"}), "traversal"),
        (_zip(tmp_path / "t3.zip", {**clean, "/tmp/evil.json": b"{}"}), "absolute path"),
        (_tar(tmp_path / "t4.tar.gz", {**clean, "/etc/evil.json": b"{}"}), "absolute path"),
        (_tar(tmp_path / "t5.tar.gz", clean, symlink="skills/a-0123456789ab.json"), "link"),
        (_zip(tmp_path / "t6.zip", clean, symlink="skills/a-0123456789ab.json"), "symbolic link"),
        (_zip(tmp_path / "t7.zip", bad_json), "invalid JSON"),
        (_zip(tmp_path / "t8.zip", bad_schema), "not a skill record"),
        (
            _zip(tmp_path / "t9.zip", {k: v for k, v in clean.items() if k != "manifest.json"}),
            "no manifest",
        ),
        (_zip(tmp_path / "t10.zip", {**clean, doc_name: clean[doc_name] + b" "}), "SHA-256"),
        (_zip(tmp_path / "t11.zip", many), "more than"),
        (
            _zip(tmp_path / "t12.zip", {**clean, "skills/big-0123456789ab.json": b" " * 50_000}),
            "bytes",
        ),
        (tmp_path / "t13.zip", "neither a zip nor a tar"),
    ]
    (tmp_path / "t13.zip").write_bytes(b"not an archive at all")
    limits = ArchiveLimits(max_members=5, max_member_bytes=40_000)
    for archive, why in cases:
        with pytest.raises(ArchiveRejectedError, match="nothing imported") as e:
            mem.import_(archive, limits=limits)
        assert any(why in p for p in e.value.problems), (archive.name, e.value.problems)
        after = {p.name: p.read_bytes() for p in documents(tmp_path / "memory")}
        assert after == before, archive.name
    assert not (tmp_path / "evil.json").exists() and not Path("/tmp/evil.json").exists()
    small = ArchiveLimits(max_archive_bytes=10)
    with pytest.raises(ArchiveRejectedError, match="more than 10"):
        mem.import_(tmp_path / "t1.zip", limits=small)
    assert mem.import_(_zip(tmp_path / "ok.zip", clean)).added  # the clean one imports
