"""The cell cache: each finished evaluation cell as one JSON file, named by a hash of what made it.

The key hashes the cell function (module and qualified name), its arguments as canonical JSON
and the code version (`mars_skills.__version__` plus a hash of the package's source files), so a
changed argument or a changed line of the package misses the cache and the cell runs again.
Writes are atomic; a file that cannot be read is a miss, never an error.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

SCHEMA_VERSION = 1
KIND = "mars-eval-cell"


def canonical(value: Any) -> Any:
    """`value` as plain JSON data, the same in every process: dataclasses and pydantic models
    as their fields plus `__type__`, a Path as its string plus its content's sha256 when it is
    a file, tuples and sets as lists, mappings as dicts (str keys). TypeError, naming the
    type, for anything else."""
    if isinstance(value, enum.Enum):
        return canonical(value.value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, Path):
        out: dict[str, Any] = {"__type__": "Path", "path": value.as_posix()}
        if value.is_file():
            out["sha256"] = hashlib.sha256(value.read_bytes()).hexdigest()
        return out
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"__type__": _name(type(value))} | fields
    if hasattr(value, "model_dump") and hasattr(type(value), "model_fields"):  # pydantic
        return {"__type__": _name(type(value))} | canonical(value.model_dump(mode="json"))
    if isinstance(value, list | tuple):
        return [canonical(v) for v in value]
    if isinstance(value, set | frozenset):
        return sorted((canonical(v) for v in value), key=_dumps)
    if isinstance(value, Mapping):
        if not all(isinstance(k, str) for k in value):
            raise TypeError(f"a cache key needs str dict keys, got {sorted(map(repr, value))}")
        return {k: canonical(v) for k, v in value.items()}
    raise TypeError(
        f"a cache key cannot hold a {_name(type(value))}; pass JSON-able arguments "
        "(numbers, strings, lists, dicts, Paths, dataclasses or pydantic models of them)"
    )


def _name(t: type) -> str:
    return f"{t.__module__}.{t.__qualname__}"


def _dumps(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def digest(value: Any) -> str:
    """The sha256 (hex) of `value`'s canonical JSON."""
    return hashlib.sha256(_dumps(canonical(value)).encode()).hexdigest()


@functools.cache
def code_version() -> str:
    """`<__version__>+<sha256 prefix>` over the package's *.py and *.toml files (their paths
    and bytes); computed once per process."""
    import mars_skills

    root = Path(mars_skills.__file__).parent
    digest = hashlib.sha256()
    for path in sorted([*root.rglob("*.py"), *root.rglob("*.toml")]):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return f"{mars_skills.__version__}+{digest.hexdigest()[:16]}"


def function_name(fn: Callable[..., Any]) -> str:
    """`module:qualname` of a top-level function."""
    return f"{fn.__module__}:{fn.__qualname__}"


@dataclasses.dataclass(frozen=True)
class CellCache:
    """The cells under `folder`, one `<key>.json` each."""

    folder: Path

    def key(self, fn: Callable[..., Any], job: tuple[Any, ...]) -> str:
        """The sha256 (hex) of the function's name, the job's canonical JSON and the code."""
        return digest({"fn": function_name(fn), "args": job, "code": code_version()})

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def load(self, key: str) -> dict[str, Any] | None:
        """The stored cell document (its `result` is the cell's), or None when there is none
        or the file is unreadable or not a cell of this key."""
        try:
            doc = json.loads(self.path(key).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        ok = isinstance(doc, dict) and doc.get("kind") == KIND and doc.get("key") == key
        return doc if ok and "result" in doc else None

    def forget(self, fn: Callable[..., Any], job: tuple[Any, ...]) -> None:
        """Remove the kept cell of `fn(*job)`, if there is one."""
        self.path(self.key(fn, job)).unlink(missing_ok=True)

    def store(self, key: str, fn: Callable[..., Any], job: tuple[Any, ...], result: Any) -> Any:
        """Write the cell atomically; returns the result as read back from JSON (so a fresh
        cell and a cached one look alike). TypeError for a result that is not JSON-able."""
        doc = {
            "schema_version": SCHEMA_VERSION,
            "kind": KIND,
            "key": key,
            "fn": function_name(fn),
            "code": code_version(),
            "args": canonical(job),
            "result": result,
        }
        try:
            text = json.dumps(doc, indent=1, allow_nan=True)
        except TypeError as e:
            raise TypeError(
                f"{function_name(fn)} returned a result that is not JSON-able ({e}); a cached "
                "cell returns dicts of numbers, strings, lists and dicts"
            ) from None
        self.folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=f".{key[:16]}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return json.loads(text)["result"]
