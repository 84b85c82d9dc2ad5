"""The RGB-D camera link: real loopback sockets, a real rendered frame, a recorded folder."""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest

from mars_skills.backends.camera_link import (
    HEADER,
    CameraClient,
    CameraFeedError,
    CameraLinkError,
    CameraServer,
    FolderFeed,
    SimCameraFeed,
    save_frame,
)
from mars_skills.errors import UnknownNameError
from mars_skills.observation import CameraFrame
from mars_skills.sim.render import Cameras
from mars_skills.sim.world import World


@pytest.fixture(scope="module")
def feed(make_world):
    w: World = make_world("tabletop", "ur10")
    w.reset(0)
    with SimCameraFeed(Cameras(w)) as feed:
        yield feed


def _same(a: CameraFrame, b: CameraFrame) -> None:
    assert a.name == b.name
    assert a.rgb.dtype == b.rgb.dtype == np.uint8 and np.array_equal(a.rgb, b.rgb)
    assert a.depth_m.dtype == b.depth_m.dtype == np.float32
    assert a.depth_m.tobytes() == b.depth_m.tobytes()  # bit-exact, NaN included
    assert np.array_equal(np.isnan(a.depth_m), np.isnan(b.depth_m))
    assert np.array_equal(a.K, b.K) and np.array_equal(a.T_world_camera, b.T_world_camera)


def test_header_is_the_documented_244_bytes():
    assert HEADER.size == 244


def test_rendered_frame_round_trips_bit_exact(feed):
    with CameraServer(feed, port=0) as server, CameraClient(server.host, server.port) as client:
        assert server.port != 0
        assert client.names == feed.names
        for name in feed.names:
            sent, t_sent = feed.frame(name)
            got, t_got = client.frame(name)
            _same(sent, got)
            assert got.segmentation is None and t_got == t_sent
        frames = client.frames(feed.names[:2])
        assert list(frames) == feed.names[:2]


class _Holes:
    """A feed that punches NaN holes (a real depth camera's missing returns) into real frames."""

    def __init__(self, feed: SimCameraFeed) -> None:
        self.feed = feed

    @property
    def names(self) -> list[str]:
        return self.feed.names

    def frame(self, name: str) -> tuple[CameraFrame, float]:
        f, t = self.feed.frame(name)
        depth = f.depth_m.copy()
        depth[::3, ::7] = np.nan
        return CameraFrame(f.name, f.rgb, depth, None, f.K, f.T_world_camera), t


def test_nan_depth_positions_survive_the_link(feed):
    holes = _Holes(feed)
    with CameraServer(holes) as server, CameraClient(server.host, server.port) as client:
        name = feed.names[0]
        got, _ = client.frame(name)
        assert np.isnan(got.depth_m).sum() >= got.depth_m[::3, ::7].size
        _same(holes.frame(name)[0], got)


def test_unknown_camera_names_the_valid_ones(feed):
    with CameraServer(feed) as server, CameraClient(server.host, server.port) as client:
        with pytest.raises(UnknownNameError) as e:
            client.frame("nope")
        assert all(n in str(e.value) for n in feed.names)
        assert client.frame(feed.names[0])[0].name == feed.names[0]  # the link survives


def test_bad_request_gets_a_status_and_a_message(feed):
    with CameraServer(feed) as server, socket.create_connection(("127.0.0.1", server.port)) as s:
        s.settimeout(2.0)
        s.sendall(b"HELLO\n")
        data = b""
        while len(data) < HEADER.size:
            data += s.recv(4096)
        head = HEADER.unpack(data[: HEADER.size])
        assert head[0] == b"MRGB" and head[1] == 1 and head[2] == 1
        text = data[HEADER.size :]
        while len(text) < head[3]:
            text += s.recv(4096)
        assert "LIST" in text.decode()
        assert s.recv(1) == b"", "the server hangs up after a bad request"


def test_server_closed_mid_session_raises_link_error_fast(feed):
    server = CameraServer(feed)
    client = CameraClient(server.host, server.port, timeout_s=1.0)
    client.frame(feed.names[0])
    server.close()
    t0 = time.monotonic()
    with pytest.raises(CameraLinkError, match="check the camera server"):
        client.frame(feed.names[0])
    with pytest.raises(CameraLinkError):  # reconnecting finds nobody either
        client.frame(feed.names[0])
    assert time.monotonic() - t0 < 1.0
    client.close()


def test_silent_server_times_out_instead_of_hanging():
    with socket.create_server(("127.0.0.1", 0)) as mute:  # accepts (backlog), never answers
        client = CameraClient("127.0.0.1", mute.getsockname()[1], timeout_s=0.3)
        t0 = time.monotonic()
        with pytest.raises(CameraLinkError, match="timed out"):
            _ = client.names
        assert time.monotonic() - t0 < 1.5
        client.close()


def test_garbage_reply_is_a_link_error():
    with socket.create_server(("127.0.0.1", 0)) as liar:

        def answer() -> None:
            conn, _ = liar.accept()
            with conn:
                conn.recv(100)
                conn.sendall(struct.pack("<4sHH", b"HTTP", 1, 0) + b"\0" * 236)

        t = threading.Thread(target=answer)
        t.start()
        with (
            CameraClient("127.0.0.1", liar.getsockname()[1]) as client,
            pytest.raises(CameraLinkError),
        ):
            _ = client.names
        t.join()


def test_two_clients_at_once(feed):
    with CameraServer(feed) as server:
        a, b = CameraClient(server.host, server.port), CameraClient(server.host, server.port)
        name = feed.names[0]
        want = feed.frame(name)[0]
        results: list[CameraFrame] = []

        def read(c: CameraClient) -> None:
            results.extend(c.frame(name)[0] for _ in range(3))

        threads = [threading.Thread(target=read, args=(c,)) for c in (a, b)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(results) == 6
        for r in results:
            _same(want, r)
        a.close()
        b.close()


def test_folder_feed_plays_back_saved_frames_over_the_link(feed, tmp_path):
    name = feed.names[0]
    sent, t0 = feed.frame(name)
    shifted = CameraFrame(name, 255 - sent.rgb, sent.depth_m + 1, None, sent.K, sent.T_world_camera)
    save_frame(tmp_path, name, 0, sent, t0)
    save_frame(tmp_path, name, 1, shifted, t0 + 0.5)
    folder = FolderFeed(tmp_path)
    assert folder.names == [name]
    with CameraServer(folder) as server, CameraClient(server.host, server.port) as client:
        got0, s0 = client.frame(name)
        got1, s1 = client.frame(name)
        _same(sent, got0)
        _same(shifted, got1)
        assert (s0, s1) == (t0, t0 + 0.5)
        with pytest.raises(CameraFeedError, match="ended after 2 frames"):
            client.frame(name)
        with pytest.raises(UnknownNameError, match=name):
            client.frame("other")
    folder.rewind()
    again, _ = folder.frame(name)
    _same(sent, again)


def test_folder_feed_keeps_segmentation_and_reports_bad_files(feed, tmp_path):
    f, _ = feed.frame(feed.names[0])
    seg = np.arange(f.depth_m.size, dtype=np.int32).reshape(f.depth_m.shape)
    full = CameraFrame("cam", f.rgb, f.depth_m, seg, f.K, f.T_world_camera)
    save_frame(tmp_path, "cam", 3, full, 1.0)
    (tmp_path / "cam" / "7.npz").write_bytes(b"not a zip")
    folder = FolderFeed(tmp_path)
    got, _ = folder.frame("cam")
    assert got.segmentation is not None and np.array_equal(got.segmentation, full.segmentation)
    with pytest.raises(CameraFeedError, match=r"7\.npz"):
        folder.frame("cam")
    with pytest.raises(CameraFeedError, match="does not exist"):
        FolderFeed(tmp_path / "missing")
