"""The paper's own figures, transcribed from its Tables II, III and IV (MARS, arXiv preprint;
/work/shared/reference/paper-mars.txt, "IV. Results"), and the trial counts they imply.

The paper's agents are GPT-4o (planning), GPT-5o (monitoring) and GPT-5-mini (scene-graph
captions) in IsaacLab and, for the ReBeL rows, on a real igus ReBeL. It states T ∈ {5, 7, 10}
trials; the counts per row below are read off its figures: S_R in sevenths (29 %, 43 %, 57 %,
71 %, 86 %) means 7 trials, T_S = 5 on a failure means 5 trials, the other rows 10. Table IV's
columns are in fifths for MARS (5 chains: avg. length 18/5 = 3.6) and in sevenths for
MARS-NoMonitor (7 chains: 24/7 = 3.4; the paper prints 6/7 as 87 %).
"""

from __future__ import annotations

from dataclasses import dataclass

PAPER_AGENTS = (
    "GPT-4o planner, GPT-5o monitor, GPT-5-mini captions (IsaacLab; ReBeL rows on the real arm)"
)

# Table II columns -> our variants (eval/table2.py)
TABLE_II_VARIANTS = {
    "planner_only": "Planner-Only",
    "no_monitor": "Planner-Memory",
    "mars": "MARS",
}
TABLE_III_VARIANTS = {"no_memory": "MARS-NoMemory", "mars": "MARS"}
TABLE_IV_VARIANTS = {"mars": "MARS", "no_monitor": "MARS-NoMonitor"}


@dataclass(frozen=True)
class PaperCell:
    """One variant's figures in one row: T_S (trials to first success; T = never) and S_R."""

    T_S: float
    S_R: float


@dataclass(frozen=True)
class PaperRow:
    """A row of Table II or III: our Table II row name (eval/table2.py `Row.name`), the
    paper's robot label, the trials it implies, and its figures per variant."""

    task: str
    robot: str
    trials: int
    cells: dict[str, PaperCell]


TABLE_II: tuple[PaperRow, ...] = (
    PaperRow(
        "Open Drawer",
        "UR10E (sim)",
        10,
        {
            "planner_only": PaperCell(10, 0.0),
            "no_monitor": PaperCell(10, 0.0),
            "mars": PaperCell(2, 0.80),
        },
    ),
    PaperRow(
        "Close Drawer",
        "UR10 (sim)",
        10,
        {
            "planner_only": PaperCell(10, 0.0),
            "no_monitor": PaperCell(10, 0.0),
            "mars": PaperCell(1, 0.70),
        },
    ),
    PaperRow(
        "Move Slider",
        "UR10E (sim)",
        10,
        {
            "planner_only": PaperCell(10, 0.0),
            "no_monitor": PaperCell(10, 0.0),
            "mars": PaperCell(2, 0.70),
        },
    ),
    PaperRow(
        "Press Button",
        "UR10E (sim)",
        5,
        {
            "planner_only": PaperCell(5, 0.0),
            "no_monitor": PaperCell(5, 0.0),
            "mars": PaperCell(1, 0.80),
        },
    ),
    PaperRow(
        "Pick and Place Cube",
        "UR10 (sim)",
        10,
        {
            "planner_only": PaperCell(0, 1.0),
            "no_monitor": PaperCell(0, 1.0),
            "mars": PaperCell(0, 1.0),
        },
    ),
    PaperRow(
        "Pick and Place Cup in Basket",
        "UR10 (sim)",
        10,
        {
            "planner_only": PaperCell(10, 0.0),
            "no_monitor": PaperCell(10, 0.0),
            "mars": PaperCell(4, 0.60),
        },
    ),
    PaperRow(
        "Pick and Place Concave Box",
        "Iguus Rebel (real)",
        7,
        {
            "planner_only": PaperCell(2, 0.29),
            "no_monitor": PaperCell(3, 0.43),
            "mars": PaperCell(1, 0.71),
        },
    ),
    PaperRow(
        "Pick and Place Cup",
        "Iguus Rebel (real)",
        7,
        {
            "planner_only": PaperCell(2, 0.29),
            "no_monitor": PaperCell(2, 0.57),
            "mars": PaperCell(1, 0.86),
        },
    ),
)
TABLE_II_MEAN = {
    "planner_only": PaperCell(6.13, 0.20),
    "no_monitor": PaperCell(6.25, 0.25),
    "mars": PaperCell(1.5, 0.77),
}

TABLE_III: tuple[PaperRow, ...] = (
    PaperRow(
        "Close Drawer",
        "UR10 (sim)",
        10,
        {"no_memory": PaperCell(2, 0.20), "mars": PaperCell(2, 0.70)},
    ),
    PaperRow(
        "Pick and Place Concave Box",
        "Iguus Rebel (real)",
        7,
        {"no_memory": PaperCell(1, 0.57), "mars": PaperCell(1, 0.71)},
    ),
)
TABLE_III_MEAN = {"no_memory": PaperCell(1.5, 0.39), "mars": PaperCell(1.5, 0.705)}


@dataclass(frozen=True)
class PaperChains:
    """A row of Table IV: the share of 5-task chains completed up to each length 1–5, the
    average completed length, and the chains it implies."""

    success_by_position: tuple[float, float, float, float, float]
    avg_len: float
    chains: int


TABLE_IV = {
    "mars": PaperChains((1.00, 0.80, 0.80, 0.60, 0.40), 3.6, 5),
    "no_monitor": PaperChains((1.00, 0.87, 0.87, 0.57, 0.14), 3.4, 7),
}
