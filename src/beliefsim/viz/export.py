"""GIF (Pillow, fast octree quantizer, one palette) and MP4 (imageio-ffmpeg, extra
``video``) export.

The frames are the window's frames (``Scene.draw``), at ``fps`` frames per
second of the output and ``speed`` simulated seconds per second. Written to a
temporary name and renamed into place when complete; a progress bar while
encoding. GIF stores frame durations in hundredths of a second, so durations
are spread so that their running sum stays exact: frame i lasts
round(100 (i + 1) / fps) - round(100 i / fps) centiseconds.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from PIL import Image

from beliefsim.errors import BeliefsimError
from beliefsim.progress import Progress
from beliefsim.record.outputs import MARK_TEXT, check_file
from beliefsim.viz.scene import Scene
from beliefsim.viz.view import ViewState, require_pygame

FORMATS = (".gif", ".mp4", ".png")


def gif_durations_ms(n: int, fps: float) -> list[int]:
    """Per-frame durations (ms, multiples of 10) whose running sum tracks i / fps exactly."""
    cs = [round(100 * (i + 1) / fps) - round(100 * i / fps) for i in range(n)]
    return [10 * max(c, 1) for c in cs]


def _frames(scene: Scene, fps: float, speed: float, state: ViewState, quiet: bool):  # type: ignore[no-untyped-def]
    pygame = require_pygame()
    times = scene.frame_times(fps, speed)
    surf = pygame.Surface(scene.view.size)
    with Progress(len(times), "frames", label="encoding", quiet=quiet) as bar:
        for t in times.tolist():
            state.play_time = t
            scene.draw(surf, scene.event_at(t), state)
            yield np.ascontiguousarray(pygame.surfarray.array3d(surf).swapaxes(0, 1))
            bar.advance()


def export(
    scene: Scene,
    path: str | Path,
    fps: float = 15.0,
    speed: float | None = None,
    state: ViewState | None = None,
    quiet: bool = False,
) -> Path:
    """Write the animation to ``path`` (.gif or .mp4; .png: the last frame)."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise BeliefsimError(f"--save {path}: expected a .gif, .mp4 or .png file name, got {ext!r}")
    if not fps > 0:
        raise BeliefsimError(f"--fps: expected a positive number, got {fps}")
    state = state or ViewState()
    speed = speed if speed is not None else state.speed
    if not speed > 0:
        raise BeliefsimError(f"--speed: expected a positive number, got {speed}")
    state.speed = speed
    check_file(path, "--save")
    parent = path.parent if str(path.parent) else Path(".")
    if ext == ".mp4":
        try:
            import imageio_ffmpeg
        except ImportError:
            raise BeliefsimError(
                "MP4 export needs imageio-ffmpeg: pip install 'beliefsim[video]'"
            ) from None
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=ext, dir=parent)
        os.close(fd)
    except OSError as err:
        raise BeliefsimError(f"--save {path}: cannot write there: {err.strerror or err}") from None
    tmp = Path(tmp_name)
    try:
        if ext == ".gif":
            _gif(scene, tmp, fps, speed, state, quiet)
        elif ext == ".mp4":
            _mp4(imageio_ffmpeg, scene, tmp, fps, speed, state, quiet)
        else:
            from PIL import Image

            e = scene.n_events - 1
            state.play_time = float(scene.t_disp[e])
            from PIL.PngImagePlugin import PngInfo

            info = PngInfo()
            info.add_text("Software", MARK_TEXT)
            Image.fromarray(scene.render(e, state)).save(tmp, format="PNG", pnginfo=info)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _palette(scene: Scene, fps: float, speed: float, state: ViewState) -> Image.Image:
    """One 256-colour palette for the whole GIF, from the first, middle and last frames.

    The scene draws with a small fixed set of colours and their fades, so a shared
    palette loses nothing visible and maps each frame in a fraction of the time a
    per-frame quantizer takes (and the GIF keeps one global colour table).
    """
    from PIL import Image

    times = scene.frame_times(fps, speed)
    picks = sorted({0, len(times) // 2, len(times) - 1})
    saved = state.play_time
    rows = []
    for i in picks:
        state.play_time = float(times[i])
        rows.append(scene.render(scene.event_at(float(times[i])), state))
    state.play_time = saved
    sample = Image.fromarray(np.concatenate(rows, axis=0))
    return sample.quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


def _gif(scene: Scene, tmp: Path, fps: float, speed: float, state: ViewState, quiet: bool) -> None:
    from PIL import Image

    pal = _palette(scene, fps, speed, state)
    images = [
        Image.fromarray(f).quantize(palette=pal, dither=Image.Dither.NONE)
        for f in _frames(scene, fps, speed, state, quiet)
    ]
    durations = gif_durations_ms(len(images), fps)
    images[0].save(
        tmp,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=durations,
        loop=0,
        optimize=False,
        disposal=1,
        comment=MARK_TEXT.encode("ascii"),
    )


def _mp4(
    ff: object, scene: Scene, tmp: Path, fps: float, speed: float, state: ViewState, quiet: bool
) -> None:
    W, H = scene.view.size
    W2, H2 = W - W % 2, H - H % 2  # yuv420p needs even sizes
    writer = ff.write_frames(  # type: ignore[attr-defined]
        str(tmp),
        (W2, H2),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        quality=7,
        macro_block_size=1,
        output_params=["-movflags", "+faststart", "-metadata", f"comment={MARK_TEXT}"],
        ffmpeg_log_level="error",
    )
    writer.send(None)
    try:
        for f in _frames(scene, fps, speed, state, quiet):
            writer.send(np.ascontiguousarray(f[:H2, :W2]))
    finally:
        writer.close()
