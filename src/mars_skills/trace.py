"""Episode traces: one JSON-lines event log per run, plus images, scene graphs and prompts.

Layout of a run folder:
    events.jsonl                 one event per line: {"t": wall s, "trial", "step", "kind", ...}
    trial_<k>/step_<j>_before.png, _after.png, _before_graph.json, _after_graph.json
    prompts/<n>.json             each model request (images as hashes) and its answer
    summary.json                 the run's metrics
API keys never reach a trace: clients redact them and the trace only stores what they return.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image


def _jsonable(x: Any) -> Any:
    if hasattr(x, "model_dump"):
        return x.model_dump(mode="json")
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    return x


class Trace:
    """Writes one run's trace into `root` (None: keeps events in memory only)."""

    def __init__(self, root: Path | None) -> None:
        self.root = root
        self.events: list[dict[str, Any]] = []
        self._t0 = time.perf_counter()
        self._prompts = 0
        if root is not None:
            root.mkdir(parents=True, exist_ok=True)
            (root / "events.jsonl").write_text("", encoding="utf-8")

    def event(self, kind: str, trial: int, step: int, **data: Any) -> dict[str, Any]:
        ev = {
            "t": round(time.perf_counter() - self._t0, 4),
            "trial": trial,
            "step": step,
            "kind": kind,
            **_jsonable(data),
        }
        self.events.append(ev)
        if self.root is not None:
            with (self.root / "events.jsonl").open("a", encoding="utf-8") as f:
                f.write(json.dumps(ev) + "\n")
        return ev

    def image(self, trial: int, step: int, name: str, rgb: np.ndarray | None) -> str | None:
        if self.root is None or rgb is None or rgb.size == 0:
            return None
        rel = f"trial_{trial}/step_{step}_{name}.png"
        (self.root / rel).parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(rgb).save(self.root / rel)
        return rel

    def graph(self, trial: int, step: int, name: str, graph: Any) -> str | None:
        if self.root is None:
            return None
        rel = f"trial_{trial}/step_{step}_{name}_graph.json"
        (self.root / rel).parent.mkdir(parents=True, exist_ok=True)
        (self.root / rel).write_text(graph.to_json(indent=1), encoding="utf-8")
        return rel

    def prompt(self, request: Any, answer: Any) -> str | None:
        self._prompts += 1
        if self.root is None:
            return None
        rel = f"prompts/{self._prompts:04d}.json"
        (self.root / rel).parent.mkdir(parents=True, exist_ok=True)
        (self.root / rel).write_text(
            json.dumps({"request": _jsonable(request), "answer": _jsonable(answer)}, indent=1),
            encoding="utf-8",
        )
        return rel

    def write_json(self, name: str, data: Any) -> None:
        if self.root is not None:
            (self.root / name).write_text(json.dumps(_jsonable(data), indent=2), encoding="utf-8")


def read_events(root: Path) -> list[dict[str, Any]]:
    """The events of a run folder, in order."""
    path = root / "events.jsonl"
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line]
