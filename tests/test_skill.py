"""Skill documents: schema, round trip, and one clear line per bad field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mars_skills.skill import (
    FacingSide,
    Plan,
    Skill,
    SkillFileError,
    load_document,
    load_skill,
    parse_document,
    parse_facing,
    skill_schema,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "skills"

MINIMAL = {
    "name": "pick cube",
    "target_object": "cube",
    "controller": {"type": "mpc", "inputs": {"waypoints": [{"offset_m": [0, 0, -0.1]}, {}]}},
}


def test_schema_names_every_bauplan_field():
    props = skill_schema()["properties"]
    for field in (
        "name",
        "description",
        "target_object",
        "target_object_description",
        "grasp_pose",
        "controller",
        "gripper_policy",
        "preconditions",
        "termination",
        "timeout_s",
        "schema_version",
        "provenance",
    ):
        assert field in props, field


def test_round_trip_is_identity():
    skill = Skill.model_validate(
        {
            **MINIMAL,
            "termination": {
                "required": [{"subject": "robot", "predicate": "gripping", "object": "cube"}]
            },
            "gripper_policy": {"mode": "close_when_near", "reference": "grasp", "tau_m": 0.02},
        }
    )
    again = parse_document(skill.to_json())
    assert again == skill
    assert json.loads(again.to_json()) == json.loads(skill.to_json())


@pytest.mark.parametrize(
    ("patch", "expected"),
    [
        ({"name": ""}, "name: String should have at least 1 character"),
        ({"controller": {"type": "pid"}}, "controller: controller type must be 'mpc' or 'osc'"),
        ({"gripper_policy": {"mode": "sometimes"}}, "gripper_policy.mode: Input should be"),
        ({"gripper_policy": {"tau_m": -1}}, "gripper_policy.tau_m: Input should be greater than 0"),
        ({"colour": "red"}, "colour: unknown field"),
        ({"timeout_s": 0}, "timeout_s: Input should be greater than 0"),
        (
            {"termination": {"required": [{"subject": "cube", "predicate": "inside"}]}},
            "predicate 'inside' needs an object",
        ),
        (
            {"termination": {"required": [{"subject": "cube", "predicate": "levitating"}]}},
            "termination.required.0.predicate: Input should be",
        ),
        (
            {"controller": {"type": "mpc", "inputs": {"waypoints": []}}},
            "controller.mpc.inputs.waypoints: Tuple should have at least 1 item",
        ),
        (
            {
                "controller": {
                    "type": "osc",
                    "inputs": {"waypoints": [{}]},
                    "hyperparameters": {"stiffness": [1, 2]},
                }
            },
            "controller.osc.hyperparameters.stiffness",
        ),
    ],
)
def test_each_malformed_field_gives_one_clear_line(patch, expected):
    doc = {**MINIMAL, **patch}
    with pytest.raises(SkillFileError) as e:
        parse_document(json.dumps(doc), "bad.json")
    assert any(
        line.startswith("bad.json: ") and expected in line for line in str(e.value).splitlines()
    )


def test_several_bad_fields_are_all_named():
    doc = {**MINIMAL, "name": "", "timeout_s": -3, "extra": 1}
    with pytest.raises(SkillFileError) as e:
        parse_document(json.dumps(doc), "bad.json")
    assert len(e.value.problems) == 3


def test_invalid_json_and_missing_file(tmp_path: Path):
    with pytest.raises(SkillFileError, match=r"bad\.json: invalid JSON at line 1"):
        parse_document("{nope", "bad.json")
    with pytest.raises(SkillFileError, match="cannot read"):
        load_skill(tmp_path / "missing.json")
    with pytest.raises(SkillFileError, match="a skill is a JSON object"):
        parse_document("[1, 2]", "list.json")


def test_every_example_document_validates():
    files = sorted(f for f in EXAMPLES.glob("**/*.json") if f.name != "benchmark.json")
    assert files, "examples/skills holds the reference skills"
    for f in files:
        doc = load_document(f)
        assert isinstance(doc, Skill | Plan)


@pytest.mark.parametrize("cand", ["facing", "facing+40", "facing-30/45", "facing+12.5/90", "front"])
def test_facing_candidates_validate(cand):
    skill = Skill.model_validate({**MINIMAL, "grasp_pose": {"candidate": cand, "pitch_deg": 7}})
    assert skill.grasp_pose.candidate == cand
    assert parse_document(skill.to_json()) == skill


def test_parse_facing_reads_turn_and_step():
    assert parse_facing("front") is None
    assert parse_facing("facing") == FacingSide(0.0, 0.0)
    assert parse_facing("facing+48/45") == FacingSide(48.0, 45.0)
    assert parse_facing("facing-30") == FacingSide(-30.0, 0.0)


@pytest.mark.parametrize(
    ("patch", "expected"),
    [
        ({"grasp_pose": {"candidate": "facing40"}}, "grasp_pose.candidate: grasp candidate"),
        ({"grasp_pose": {"candidate": "facing+200"}}, "within ±180 degrees"),
        ({"grasp_pose": {"candidate": "facing+10/270"}}, "at most 180 degrees"),
        ({"grasp_pose": {"pitch_deg": 60}}, "grasp_pose.pitch_deg: Input should be less than"),
    ],
)
def test_bad_facing_and_pitch_fields_give_one_clear_line(patch, expected):
    with pytest.raises(SkillFileError) as e:
        parse_document(json.dumps({**MINIMAL, **patch}), "bad.json")
    assert any(expected in line for line in str(e.value).splitlines()), str(e.value)


def test_schema_documents_the_facing_form_and_the_pitch():
    grasp = skill_schema()["$defs"]["GraspChoice"]["properties"]  # type: ignore[index]
    assert "facing" in grasp["candidate"]["description"]
    assert "pitch_deg" in grasp
