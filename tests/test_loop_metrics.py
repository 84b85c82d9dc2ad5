"""The loop's figures say only what was measured: monitor accuracy per verdict, and only where
a monitor judged; no score without a task."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from mars_skills.agents.offline import OfflineMonitor, OfflinePlanner
from mars_skills.agents.protocol import MonitorContext, Verdict
from mars_skills.backends.sim import SimSession
from mars_skills.loop import LoopConfig, run_loop
from mars_skills.sim.tasks import get_task


@pytest.fixture(scope="module")
def calvin() -> Iterator[SimSession]:
    with SimSession("calvin", robot="ur10e") as session:
        yield session


class Contrarian:
    """Wraps the offline monitor and flips its "task complete" judgement on every other
    verdict, so the truth of each verdict is known."""

    def __init__(self) -> None:
        self.inner, self.n = OfflineMonitor(seed=0), 0
        self.said: list[bool] = []

    def evaluate(self, ctx: MonitorContext) -> Verdict:
        v = self.inner.evaluate(ctx)
        flip = self.n % 2 == 1
        self.n += 1
        said = v.task_complete != flip
        self.said.append(said)
        return v.model_copy(update={"task_complete": said})


def test_monitor_accuracy_is_measured_per_verdict(calvin: SimSession) -> None:
    monitor = Contrarian()
    result = run_loop(
        calvin,
        "open the drawer",
        OfflinePlanner(),
        monitor,
        LoopConfig(trials=2, max_skills=3, seed=0),
        task=get_task("calvin", "open_drawer"),
    )
    # every verdict is judged against the oracle at that moment, not only the trial's last
    assert len(result.judgements) == monitor.n >= 2
    assert [said for said, _ in result.judgements] == monitor.said
    agreed = sum(said == truth for said, truth in result.judgements)
    assert result.monitor_accuracy == pytest.approx(agreed / monitor.n)
    assert result.summary()["monitor_verdicts_scored"] == monitor.n
    # the flipped verdicts disagree with the oracle wherever the unflipped ones agree
    assert result.monitor_accuracy < 1.0


def test_no_monitor_means_no_monitor_accuracy(calvin: SimSession) -> None:
    result = run_loop(
        calvin,
        "open the drawer",
        OfflinePlanner(),
        None,
        LoopConfig(trials=1, max_skills=2, seed=0),
        task=get_task("calvin", "open_drawer"),
    )
    s = result.summary()
    assert s["S_R"] is not None
    assert s["monitor_accuracy"] is None and s["monitor_verdicts_scored"] == 0
    assert all(t.judged_done is None for t in result.trials)


def test_no_task_means_no_score(calvin: SimSession) -> None:
    result = run_loop(
        calvin,
        "open the drawer",
        OfflinePlanner(),
        OfflineMonitor(seed=0),
        LoopConfig(trials=1, max_skills=2, seed=0),
    )
    s = result.summary()
    assert s["scored"] is False
    assert (s["S_R"], s["T_S"], s["monitor_accuracy"]) == (None, None, None)
    assert s["per_trial"][0]["success"] is None


class SameSkillPlanner:
    """Proposes the same skill every step (as a planner whose goal check never fires)."""

    def __init__(self) -> None:
        self.inner = OfflinePlanner()
        self.first: object = None

    def propose(self, ctx):  # type: ignore[no-untyped-def]
        if self.first is None:
            self.first = self.inner.propose(ctx)
        return self.first


class AlwaysSuccess:
    def evaluate(self, ctx: MonitorContext) -> Verdict:
        return Verdict(outcome="success", feedback="looks fine", remember=True)


def test_memory_counts_a_skill_once_per_trial(calvin: SimSession, tmp_path) -> None:
    from mars_skills.memory import SkillMemory

    memory = SkillMemory(tmp_path / "mem")
    run_loop(
        calvin,
        "open the drawer",
        SameSkillPlanner(),
        AlwaysSuccess(),
        LoopConfig(trials=2, max_skills=3, seed=0),
        task=get_task("calvin", "open_drawer"),
        memory=memory,
    )
    (record,) = memory.list().records
    assert record.stats.attempts == 2 and record.stats.successes == 2  # 2 trials, 6 verdicts


class Watching:
    """The offline agents, noting whether each call got a picture."""

    def __init__(self) -> None:
        self.planner, self.monitor = OfflinePlanner(), OfflineMonitor(seed=0)
        self.pictures: list[bool] = []

    def propose(self, ctx):  # type: ignore[no-untyped-def]
        self.pictures.append(ctx.image_rgb is not None)
        return self.planner.propose(ctx)

    def evaluate(self, ctx: MonitorContext) -> Verdict:
        self.pictures += [ctx.image_before is not None, ctx.image_after is not None]
        return self.monitor.evaluate(ctx)


def test_without_images_the_agents_get_none_and_the_run_is_the_same(calvin: SimSession) -> None:
    runs = []
    for images in (True, False):
        agents = Watching()
        result = run_loop(
            calvin,
            "open the drawer",
            agents,
            agents,
            LoopConfig(trials=1, max_skills=2, seed=0, images=images),
            task=get_task("calvin", "open_drawer"),
        )
        assert agents.pictures and set(agents.pictures) == {images}
        runs.append({k: v for k, v in result.summary().items() if "wall_s" not in k})
        for trial in runs[-1]["per_trial"]:
            del trial["wall_s"]
    assert runs[0] == runs[1]
