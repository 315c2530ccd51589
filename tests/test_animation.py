"""The animation: frames rendered alone, GIF/MP4 read back, and the real window under Xvfb."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from beliefsim.record.reader import load_run
from beliefsim.viz.export import gif_durations_ms
from beliefsim.viz.scene import Scene
from beliefsim.viz.view import LAYERS, ViewState


@pytest.fixture(scope="module")
def recs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from beliefsim.cli import main

    root = tmp_path_factory.mktemp("anim")
    out = {}
    for name, args in (
        ("q1", ["run", "q1", "--seed", "2", "--set", "steps=96"]),
        ("q2b", ["run", "q2b", "--seed", "2", "--set", "steps=120"]),
        ("q2b-mis", ["run", "q2b", "--seed", "2", "--set", "steps=120",
                     "--set", "filter.process_noise_scale=4"]),
    ):  # fmt: skip
        assert main([*args, "--out", str(root / name)]) == 0
        out[name] = root / name
    return out


def _scene(*paths: Path, **kw: object) -> Scene:
    return Scene([(p.name, load_run(p)) for p in paths], size=(640, 480), **kw)  # type: ignore[arg-type]


def test_any_frame_renders_alone_and_deterministically(recs: dict[str, Path]) -> None:
    sc = _scene(recs["q2b"], recs["q2b-mis"])
    for e in (0, sc.n_events // 2, sc.n_events - 1):
        a = sc.render(e)
        assert a.shape == (480, 640, 3) and a.dtype == np.uint8
        np.testing.assert_array_equal(a, sc.render(e))  # a function of (records, event)
        assert len(np.unique(a.reshape(-1, 3), axis=0)) > 20  # something is drawn
    # an update row shows its cue (red ring) and differs from the predict row before it
    u = int(sc.updates[3])
    assert not np.array_equal(sc.render(u), sc.render(u - 1))


def test_layers_toggle_what_is_drawn(recs: dict[str, Path]) -> None:
    sc = _scene(recs["q2b"])
    e = sc.n_events - 1
    full = sc.render(e)
    for name in ("truth", "ellipse", "grid", "hud", "legend"):
        st = ViewState(play_time=float(sc.t_disp[e]))
        st.layers[name] = False
        assert not np.array_equal(sc.render(e, st), full), name
    assert len(LAYERS) == 9


def test_scene_refuses_records_of_different_truths(recs: dict[str, Path]) -> None:
    from beliefsim.errors import BeliefsimError

    with pytest.raises(BeliefsimError, match="same truth"):
        _scene(recs["q1"], recs["q2b"])


def test_gif_durations_are_exact() -> None:
    d = gif_durations_ms(30, 15.0)
    assert sum(d) == 2000 and all(x % 10 == 0 for x in d)
    d = gif_durations_ms(300, 30.0)  # 33.3 ms is not a GIF duration: 30/40 spread, sum exact
    assert sum(d) == 10000 and set(d) <= {30, 40}


def test_gif_export_reads_back(cli, recs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "q2b.gif"
    r = cli("animate", str(recs["q2b"]), "--save", str(out), "--fps", "10", "--speed", "5",
            "--size", "480x360")  # fmt: skip
    assert r.code == 0, r.err
    assert "encoding" in r.err  # the progress bar
    sc = _scene(recs["q2b"])
    n = len(sc.frame_times(10.0, 5.0))
    with Image.open(out) as im:
        assert im.format == "GIF" and im.size == (480, 360) and im.n_frames == n
        total, frames = 0, []
        for i in range(im.n_frames):
            im.seek(i)
            total += im.info["duration"]
            if i in (0, n - 1):
                frames.append(np.asarray(im.convert("RGB")))
    assert total == round(100 * n / 10.0) * 10  # n frames at 10 fps, to the centisecond
    assert not np.array_equal(frames[0], frames[1])
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_mp4_export_reads_back(cli, recs: dict[str, Path], tmp_path: Path) -> None:
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "q1.mp4"
    r = cli("animate", str(recs["q1"]), "--save", str(out), "--fps", "12", "--speed", "4",
            "--size", "480x360", "--quiet")  # fmt: skip
    assert r.code == 0, r.err
    n_frames, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    n = len(_scene(recs["q1"]).frame_times(12.0, 4.0))
    assert n_frames == n and secs == pytest.approx(n / 12.0, abs=0.1)
    reader = imageio_ffmpeg.read_frames(str(out))
    try:
        meta = next(reader)
        first = np.frombuffer(next(reader), dtype=np.uint8).reshape(360, 480, 3)
    finally:
        reader.close()
    assert tuple(meta["size"]) == (480, 360) and meta["fps"] == pytest.approx(12.0)
    assert first.std() > 5  # a drawn frame, not a flat colour


def test_mp4_without_the_extra_says_how_to_install(cli, recs, tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    r = cli("animate", str(recs["q1"]), "--save", str(tmp_path / "x.mp4"), "--quiet")
    assert r.code == 2 and "pip install 'beliefsim[video]'" in r.err
    assert not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--save", "x.txt"], "expected a .gif, .mp4 or .png"),
        (["--size", "big"], "--size: expected WIDTHxHEIGHT"),
        (["--speed", "0"], "--speed: expected a positive number"),
        (["--exaggerate", "-1"], "--exaggerate: expected a positive number"),
    ],
)
def test_animate_bad_arguments(cli, recs, tmp_path, args, message) -> None:
    r = cli(
        "animate", str(recs["q1"]), *[a.replace("x.txt", str(tmp_path / "x.txt")) for a in args]
    )
    assert r.code == 2 and r.err.count("\n") == 1 and message in r.err, r.err
    assert not list(tmp_path.iterdir())


def test_no_display_is_a_clear_error(cli, recs, monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("SDL_VIDEODRIVER", "x11")
    r = cli("animate", str(recs["q1"]))
    assert r.code == 2 and "--save" in r.err


@pytest.fixture(scope="module")
def xvfb() -> str:
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (make test installs it as root through apt)")
    display = f":{90 + os.getpid() % 500}"
    proc = subprocess.Popen([exe, display, "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    time.sleep(1.0)
    if proc.poll() is not None:
        pytest.skip("Xvfb did not start")
    yield display
    proc.terminate()
    proc.wait(timeout=10)


def test_the_real_window_plays_under_xvfb(xvfb: str, recs: dict[str, Path], tmp_path: Path) -> None:
    env = {**os.environ, "DISPLAY": xvfb, "SDL_VIDEODRIVER": "x11"}
    keys = "wait:5,space,right,right,s,plus,minus,2,2,r,wait:3,left,s,q"
    r = subprocess.run(
        [sys.executable, "-m", "beliefsim", "animate", str(recs["q2b"]), str(recs["q2b-mis"]),
         "--keys", keys, "--screenshots", str(tmp_path), "--size", "800x600"],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    shots = sorted(tmp_path.glob("*.png"))
    assert len(shots) == 2, r.stdout
    with Image.open(shots[0]) as im:
        assert im.size == (800, 600)
        assert len(im.convert("RGB").getcolors(maxcolors=1 << 20) or []) > 20


def test_drive_without_steering_is_beliefsim_run(cli, tmp_path: Path) -> None:
    # the live session draws step by step from the run's streams: same bytes as `run`
    keys = ",".join(["wait"] * 40)
    r = cli("drive", "q2b", "--seed", "5", "--keys", keys, "--out", str(tmp_path / "d"))
    assert r.code == 0, r.err
    r = cli("run", "q2b", "--seed", "5", "--set", "steps=40", "--out", str(tmp_path / "r"))
    assert r.code == 0, r.err
    for name in ("steps.csv", "summary.json"):
        assert (tmp_path / "d" / name).read_bytes() == (tmp_path / "r" / name).read_bytes(), name


def test_drive_keys_change_the_wheels_and_the_truth(cli, tmp_path: Path) -> None:
    keys = ",".join(["wait"] * 5 + ["up"] + ["wait"] * 5 + ["left"] + ["wait"] * 5 + ["q"])
    r = cli("drive", "q2a", "--keys", keys, "--out", str(tmp_path / "d"))
    assert r.code == 0, r.err
    rec = load_run(tmp_path / "d")
    pred = rec.event == 1
    u = rec.u[pred]
    assert rec.k[-1] == 17
    np.testing.assert_allclose(u[0], [5.075, 4.925])
    np.testing.assert_allclose(u[6], [5.575, 5.425])  # up: both wheels +0.5
    np.testing.assert_allclose(u[-1], [5.825, 5.175])  # left: a turn
    assert len(rec.updates()) == 2  # the sensor still reports every 8 steps


def _xdotool(display: str, *args: str, timeout: float = 30.0) -> str:
    r = subprocess.run(["xdotool", *args], env={**os.environ, "DISPLAY": display},
                       capture_output=True, text=True, timeout=timeout)  # fmt: skip
    return r.stdout.strip()


def _press(display: str, pid: int, *keys: str) -> None:
    win = _xdotool(display, "search", "--sync", "--pid", str(pid)).splitlines()[0]
    _xdotool(display, "windowfocus", "--sync", win)
    for k in keys:
        _xdotool(display, "key", k)
        time.sleep(0.4)


@pytest.fixture
def xdotool_ok(xvfb: str) -> str:
    if shutil.which("xdotool") is None:
        pytest.skip("xdotool is not installed (make test installs it as root through apt)")
    return xvfb


def test_animate_window_answers_real_key_presses(xdotool_ok: str, recs, tmp_path: Path) -> None:
    env = {**os.environ, "DISPLAY": xdotool_ok, "SDL_VIDEODRIVER": "x11"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "beliefsim", "animate", str(recs["q2b"]), "--screenshots",
         str(tmp_path), "--size", "800x600"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        _press(xdotool_ok, proc.pid, "space", "s", "q")
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.communicate()
    assert proc.returncode == 0, err
    shots = list(tmp_path.glob("*.png"))
    assert len(shots) == 1 and str(shots[0]) in out
    with Image.open(shots[0]) as im:
        assert im.size == (800, 600)


def test_drive_window_turns_with_the_arrow_keys(xdotool_ok: str, tmp_path: Path) -> None:
    env = {**os.environ, "DISPLAY": xdotool_ok, "SDL_VIDEODRIVER": "x11"}
    out = tmp_path / "drive"
    proc = subprocess.Popen(
        [sys.executable, "-m", "beliefsim", "drive", "q2a", "--speed", "4", "--out", str(out),
         "--size", "640x480"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        _press(xdotool_ok, proc.pid, "Left", "Left", "Left", "Left")
        time.sleep(1.5)
        _press(xdotool_ok, proc.pid, "Escape")
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.communicate()
    assert proc.returncode == 0, err
    rec = load_run(out)
    u = rec.u[rec.event == 1]
    turn = u[:, 0] - u[:, 1]
    # each Left adds 0.5 rad/s of wheel difference to the preset's 0.15, from the step it
    # lands on (the first may land before the first step on a slow start)
    presses = np.round((turn - 0.15) / 0.5, 9)
    assert set(presses.tolist()) <= {0.0, 1.0, 2.0, 3.0, 4.0} and presses.max() == 4.0
    assert np.all(np.diff(presses) >= 0), presses
    # The robot turned as the recorded wheels say, whatever the timing of the key presses:
    # step by step the unwrapped heading moves by T (r/L)(u_r - u_l) plus the turn-rate
    # noise (sd 0.1 rad/s, so T * 0.1 per step), and it turned more than a radian beyond
    # the unsteered 0.05 rad/s.
    sc = rec.scenario
    T, r_over_l = sc.dt, sc.motion.wheel_radius / sc.motion.wheelbase
    theta = np.unwrap(rec.truth[rec.step_end(), 2])
    expected = T * r_over_l * turn
    residual = float(np.sum(np.diff(theta) - expected))
    K = len(turn)
    assert abs(residual) < 5 * T * 0.1 * np.sqrt(K), (residual, K)
    assert float(expected.sum()) - 0.05 * T * K > 1.0, (expected.sum(), K)
