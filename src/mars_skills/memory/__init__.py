"""The skill memory 𝓜: learned skills as JSON documents on disk, and their retrieval."""

from mars_skills.memory.archive import ArchiveLimits, ArchiveRejectedError
from mars_skills.memory.equivalence import Tolerance, equivalent
from mars_skills.memory.listing import InvalidEntry, Listing
from mars_skills.memory.record import ObjectDescriptor, SkillRecord, SkillStats, record_id, slug
from mars_skills.memory.retrieval import Hit, ScoreParts, SkillIndex, Weights, search
from mars_skills.memory.store import (
    ExportReport,
    ImportReport,
    MemoryStoreError,
    SkillMemory,
    default_memory_dir,
)
from mars_skills.memory.text import BM25, TextScorer

__all__ = [
    "BM25",
    "ArchiveLimits",
    "ArchiveRejectedError",
    "ExportReport",
    "Hit",
    "ImportReport",
    "InvalidEntry",
    "Listing",
    "MemoryStoreError",
    "ObjectDescriptor",
    "ScoreParts",
    "SkillIndex",
    "SkillMemory",
    "SkillRecord",
    "SkillStats",
    "TextScorer",
    "Tolerance",
    "Weights",
    "default_memory_dir",
    "equivalent",
    "record_id",
    "search",
    "slug",
]
