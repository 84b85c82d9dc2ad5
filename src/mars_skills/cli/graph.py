"""`mars graph`, `mars bench graph` and `mars bench graph-accuracy`: the perceived scene graph."""

from __future__ import annotations

import json
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from mars_skills.cli.common import (
    JsonOpt,
    NoiseOpt,
    RobotOpt,
    SceneOpt,
    SeedOpt,
    SegmenterChoice,
    SegmenterOpt,
    bench_app,
    out,
    print_json,
    sensing,
    user_errors,
)

TruthOpt = Annotated[
    bool, typer.Option("--truth", help="Also build the truth graph and print the comparison.")
]
CameraOpt = Annotated[
    list[str] | None,
    typer.Option("--camera", "-c", help="Cameras to use (repeat; default: the static ones)."),
]


def _metrics_table(summary: dict[str, Any]) -> Table:
    t = Table("metric", "value", title="perceived vs truth")
    for k, v in summary.items():
        t.add_row(k, "—" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v))
    return t


@user_errors
def graph(
    scene: SceneOpt = "tabletop",
    robot: RobotOpt = None,
    seed: SeedOpt = 0,
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    camera: CameraOpt = None,
    as_json: JsonOpt = False,
    truth: TruthOpt = False,
) -> None:
    """Perceive the scene graph of a freshly reset scene (and compare it with the truth)."""
    from mars_skills.errors import UnknownNameError
    from mars_skills.scene.metrics import score, summarize
    from mars_skills.scene.perception import Perception
    from mars_skills.scene.segmenters import make_segmenter
    from mars_skills.scene.truth import truth_of_world
    from mars_skills.sim.render import WRIST, Cameras
    from mars_skills.sim.world import World

    sensing(segmenter, noise)  # names checked before any work
    world = World(scene, robot=robot, noise=noise)
    world.reset(seed)
    with Cameras(world) as cams:
        names = camera or [c for c in cams.names if c != WRIST]
        for c in names:
            if c not in cams.names:
                raise UnknownNameError("camera", c, cams.names)
        obs = cams.observe(cameras=names)
    seg = make_segmenter(
        segmenter.value, robot=world.robot, T_world_base=world.T_world_base, scene=world.scene
    )
    per = Perception(world.scene, world.robot, world.T_world_base, seg)
    g = per.update(obs)
    doc: dict[str, Any] = {
        "scene": world.scene.name,
        "robot": world.robot.name,
        "seed": seed,
        "segmenter": segmenter.value,
        "perception": sensing(segmenter, world.noise.name).as_dict(),
        "cameras": names,
        "timings_ms": per.timings_ms,
        "graph": json.loads(g.to_json()),
    }
    summary = None
    if truth:
        t = truth_of_world(world, per.map)
        free = [o.name for o in world.scene.objects if o.free]
        s = score(g, t, free)
        summary = summarize([s])
        doc |= {"truth": json.loads(t.to_json()), "metrics": summary, "errors": list(s.errors)}
    if as_json:
        print_json(doc)
        return
    out.print(g.to_prompt_text(), highlight=False, markup=False)
    total = sum(per.timings_ms.values())
    out.print(
        f"[dim]update {total:.1f} ms: "
        + ", ".join(f"{k} {v:.1f}" for k, v in per.timings_ms.items())
        + "[/]"
    )
    if summary is not None:
        out.print(_metrics_table(summary))
        for e in doc["errors"]:
            out.print(f"  {e}", highlight=False, markup=False)


@bench_app.command("graph")
@user_errors
def bench_graph(
    as_json: JsonOpt = False,
    repeats: Annotated[int, typer.Option(min=1, help="Timed updates per case.")] = 30,
    scene: Annotated[list[str] | None, typer.Option(help="Limit to these scenes.")] = None,
    segmenter: Annotated[
        list[SegmenterChoice] | None, typer.Option(help="Limit to these segmenters.")
    ] = None,
    noise: NoiseOpt = None,
) -> None:
    """Time each stage of a scene-graph update (two 320×240 RGB-D cameras, one core)."""
    from mars_skills.bench import graph as bench

    sensing("sim", noise)  # the noise name checked before any work
    result = bench.run(
        repeats=repeats,
        scenes=scene,
        segmenters=[s.value for s in segmenter or []] or None,
        noise=noise,
    )
    if as_json:
        print_json(result)
        return
    stages = list(result["results"][0]["stages_ms_median"]) if result["results"] else []
    t = Table("scene", "segmenter", "median ms", "p90 ms", *stages, title="graph update")
    for r in result["results"]:
        t.add_row(
            r["scene"],
            r["segmenter"],
            f"{r['total_ms_median']:.1f}",
            f"{r['total_ms_p90']:.1f}",
            *(f"{r['stages_ms_median'][s]:.1f}" for s in stages),
        )
    out.print(t)


@bench_app.command("graph-accuracy")
@user_errors
def bench_graph_accuracy(
    as_json: JsonOpt = False,
    seeds: Annotated[int, typer.Option(min=1, help="Random states per scene.")] = 50,
    segmenter: SegmenterOpt = SegmenterChoice.sim,
    noise: NoiseOpt = None,
    scene: Annotated[list[str] | None, typer.Option(help="Scenes (default: all).")] = None,
    robot: RobotOpt = None,
    static: Annotated[
        bool, typer.Option("--static", help="No random articulations or lights.")
    ] = False,
) -> None:
    """Perceived vs truth graphs over random pushed, held and articulated scene states."""
    from mars_skills.bench import graph_accuracy as bench
    from mars_skills.sim.scene_loader import builtin_scenes

    sensing(segmenter, noise)  # names checked before any work
    result = bench.run(
        scene or builtin_scenes(), seeds, segmenter.value, robot, articulate=not static, noise=noise
    )
    if as_json:
        print_json(result)
        return
    for r in result["results"]:
        out.print(
            f"[bold]{escape(r['scene'])}[/] with {r['robot']}, {r['segmenter']} segmentation, "
            f"{r.get('noise') or 'no'} noise, "
            f"{r['seeds']} seeds ({r['pushes']} pushes, {r['held']} held objects)"
        )
        out.print(_metrics_table(r["visible_objects"]))
        out.print(
            f"all objects (hidden ones included): {r['all_objects']}",
            highlight=False,
            markup=False,
        )
