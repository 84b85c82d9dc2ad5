"""Camera sources for a real lab: an Intel RealSense behind the camera link (the SDK's API as
pyrealsense2 exposes it, stood in for by a small module here: no device on this machine), the
install hints, the calibration file, and `mars camera serve`'s one-line refusals."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest
from typer.testing import CliRunner

from mars_skills.backends.camera_link import CameraClient, CameraServer
from mars_skills.backends.realsense import RealSenseFeed, load_extrinsics
from mars_skills.cli import app
from mars_skills.errors import MarsError

runner = CliRunner()
H, W = 4, 6


def _fake_rs(depth_raw: np.ndarray, rgb: np.ndarray) -> types.ModuleType:
    """The slice of pyrealsense2's API the feed uses, answering fixed frames."""
    rs = types.ModuleType("pyrealsense2")

    class Obj:
        def __init__(self, **kw: object) -> None:
            self.__dict__.update(kw)

    intr = Obj(fx=500.0, fy=501.0, ppx=3.0, ppy=2.0)
    profile = Obj(
        get_device=lambda: Obj(first_depth_sensor=lambda: Obj(get_depth_scale=lambda: 0.001)),
        get_stream=lambda s: Obj(as_video_stream_profile=lambda: Obj(get_intrinsics=lambda: intr)),
    )
    frames = Obj(
        get_depth_frame=lambda: Obj(get_data=lambda: depth_raw),
        get_color_frame=lambda: Obj(get_data=lambda: rgb),
        get_timestamp=lambda: 12_345.0,
    )

    class Config:
        def __init__(self) -> None:
            self.streams: list[tuple] = []

        def enable_device(self, serial: str) -> None:
            self.serial = serial

        def enable_stream(self, *args: object) -> None:
            self.streams.append(args)

    class Pipeline:
        def start(self, config: Config) -> Obj:
            assert len(config.streams) == 2
            return profile

        def wait_for_frames(self, timeout_ms: int) -> Obj:
            return frames

        def stop(self) -> None:
            pass

    rs.config, rs.pipeline = Config, Pipeline  # type: ignore[attr-defined]
    rs.align = lambda stream: Obj(process=lambda f: f)  # type: ignore[attr-defined]
    rs.stream = Obj(depth="depth", color="color")  # type: ignore[attr-defined]
    rs.format = Obj(z16="z16", rgb8="rgb8")  # type: ignore[attr-defined]
    return rs


def test_realsense_frames_reach_a_client_in_metres_with_holes(monkeypatch, tmp_path) -> None:
    depth_raw = np.full((H, W), 750, np.uint16)
    depth_raw[1, 2] = 0  # no depth there
    rgb = np.arange(H * W * 3, dtype=np.uint8).reshape(H, W, 3)
    monkeypatch.setitem(sys.modules, "pyrealsense2", _fake_rs(depth_raw, rgb))
    T = np.eye(4)
    T[:3, 3] = (0.1, -0.2, 1.5)
    (tmp_path / "cal.json").write_text(json.dumps({"T_world_camera": T.tolist()}))
    feed = RealSenseFeed(load_extrinsics(tmp_path / "cal.json"), name="wall")
    with CameraServer(feed) as server, CameraClient("127.0.0.1", server.port) as client:
        assert client.names == ["wall"]
        frame, time_s = client.frame("wall")
    assert time_s == pytest.approx(12.345)
    assert np.isnan(frame.depth_m[1, 2]) and np.nanmax(frame.depth_m) == pytest.approx(0.75)
    assert np.array_equal(frame.rgb, rgb)
    assert np.allclose(frame.K, [[500, 0, 3], [0, 501, 2], [0, 0, 1]])
    assert np.allclose(frame.T_world_camera, T)


def test_missing_sdk_and_bad_calibration_are_one_line(monkeypatch, tmp_path) -> None:
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import fails as if not installed
    with pytest.raises(MarsError, match=r"pip install 'mars-skills\[realsense\]'"):
        RealSenseFeed(np.eye(4))
    for text, says in [
        ("{}", "cannot read T_world_camera"),
        ('{"T_world_camera": [[1, 0], [0, 1]]}', "finite 4×4"),
        ('{"T_world_camera": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}', "not a rotation"),
    ]:
        (tmp_path / "cal.json").write_text(text)
        with pytest.raises(MarsError, match=says):
            load_extrinsics(tmp_path / "cal.json")


def test_camera_serve_refuses_in_one_line(tmp_path) -> None:
    cases = [
        ([], "give one source"),
        (["--realsense", "--folder", str(tmp_path)], "give one source"),
        (["--realsense"], "--realsense needs --extrinsics FILE"),
        (["--folder", str(tmp_path)], "no recorded frames"),
        (["--folder", str(tmp_path / "nope")], "does not exist"),
    ]
    for flags, says in cases:
        result = runner.invoke(app, ["camera", "serve", *flags, "--duration", "0"])
        assert result.exit_code == 2, result.output
        assert says in result.output and "Traceback" not in result.output
