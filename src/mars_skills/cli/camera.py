"""`mars camera serve`: a lab's RGB-D cameras on the camera link (`backends/camera_link.py`),
from an Intel RealSense or from a folder of recorded frames."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from mars_skills.cli.common import out, user_errors
from mars_skills.errors import MarsError

camera_app = typer.Typer(no_args_is_help=True, help="RGB-D cameras served on the camera link.")


@camera_app.command("serve")
@user_errors
def camera_serve(
    realsense: Annotated[
        bool, typer.Option("--realsense", help="Serve an Intel RealSense (needs pyrealsense2).")
    ] = False,
    folder: Annotated[
        Path | None, typer.Option(help="Serve recorded frames: FOLDER/<camera>/<index>.npz.")
    ] = None,
    extrinsics: Annotated[
        Path | None,
        typer.Option(help='With --realsense: JSON {"T_world_camera": 4x4} from a calibration.'),
    ] = None,
    serial: Annotated[str | None, typer.Option(help="The RealSense's serial number.")] = None,
    name: Annotated[str, typer.Option(help="The RealSense's camera name.")] = "realsense",
    host: Annotated[str, typer.Option(help="Address to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=0, max=65535, help="TCP port (0: any).")] = 8765,
    duration: Annotated[
        float | None, typer.Option(min=0.0, help="Stop after this many seconds (default: Ctrl-C).")
    ] = None,
) -> None:
    """Serve one source until Ctrl-C: `--realsense --extrinsics FILE` or `--folder DIR`."""
    from mars_skills.backends.camera_link import CameraServer, FolderFeed

    if realsense == (folder is not None):
        raise MarsError("give one source: --realsense (with --extrinsics FILE) or --folder DIR")
    feed: Any
    if realsense:
        from mars_skills.backends.realsense import RealSenseFeed, load_extrinsics

        if extrinsics is None:
            raise MarsError(
                "--realsense needs --extrinsics FILE: the camera's pose in the world from your "
                'calibration, {"T_world_camera": [[...], [...], [...], [0, 0, 0, 1]]}'
            )
        feed = RealSenseFeed(load_extrinsics(extrinsics), name=name, serial=serial)
    else:
        assert folder is not None
        feed = FolderFeed(folder)
        if not feed.names:
            raise MarsError(f"{folder}: no recorded frames (expected FOLDER/<camera>/<index>.npz)")
    try:
        server = CameraServer(feed, host, port)
    except OSError as e:
        raise MarsError(
            f"cannot listen on {host}:{port}: {e.strerror or e}; try --port 0"
        ) from None
    out.print(
        f"serving cameras {', '.join(feed.names)} on {host}:{server.port}; Ctrl-C stops",
        markup=False,
        highlight=False,
    )
    t0 = time.monotonic()
    try:
        while duration is None or time.monotonic() - t0 < duration:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        if hasattr(feed, "close"):
            feed.close()
