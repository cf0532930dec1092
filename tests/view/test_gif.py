"""GIFs: which state each frame shows, one palette true to the frames, and the file kept under its limit."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.gif import GifWriter, frame_states, gif_palette
from iiwa_mj.view.renderer import RunRenderer
from tests.view.helpers import draw, needs_gl


@needs_gl
def test_gif_frames_on_one_palette_stay_true_to_the_render(run_renderer: RunRenderer, tmp_path: Path) -> None:
    """Mapped onto the palette of the first and last frames, every frame stays within a few levels of its render.

    (Measured: a mean error of 2.4 levels in 255, against 1.5-1.8 with a
    palette per frame, and 99 % of pixels within 7 levels.)
    """
    states = np.linspace(0, run_renderer.states - 1, 6).astype(int)
    frames = [draw(run_renderer, int(state), ellipsoid=True) for state in states]
    path = tmp_path / "palette.gif"
    with GifWriter(path, fps=10, palette=gif_palette([frames[0], frames[-1]])) as gif:
        for frame in frames:
            gif.append(frame)
    written = iio.imread(path, index=None)[..., :3].astype(int)
    assert len(written) == len(frames)
    for frame, back in zip(frames, written, strict=True):
        error = np.abs(back - frame)
        assert error.mean() < 3.0
        assert np.percentile(error, 99) <= 10


def test_frame_states_follow_real_time_and_end_on_the_final_state(short_record: RunRecord) -> None:
    """At 10 frames/s in real time a frame shows every 50th tick (500 Hz); the last is the final state."""
    states, speedup = frame_states(short_record, fps=10.0, speedup=1.0, max_frames=100)
    assert speedup == 1.0
    np.testing.assert_array_equal(states, [0, 50, 100, short_record.ticks])
    capped, faster = frame_states(short_record, fps=10.0, speedup=1.0, max_frames=3)
    assert len(capped) == 3 and capped[-1] == short_record.ticks and faster > 1.0


def test_gif_writer_halves_its_frames_until_the_file_fits(tmp_path: Path) -> None:
    """Incompressible frames over the size limit are thinned (keeping the last) until the GIF fits."""
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(16, 48, 48, 3), dtype=np.uint8)
    path = tmp_path / "noise.gif"
    with GifWriter(path, fps=10, max_bytes=25_000) as gif:
        for frame in frames:
            gif.append(frame)
    gif.close()
    assert path.stat().st_size <= 25_000
    assert 2 <= gif.frames_written < 16
    assert len(iio.imread(path, index=None)) == gif.frames_written


def test_gif_writer_refuses_frames_that_cannot_fit(tmp_path: Path) -> None:
    """When even two frames exceed the limit, the writer raises and leaves no file."""
    rng = np.random.default_rng(1)
    path = tmp_path / "big.gif"
    gif = GifWriter(path, fps=10, max_bytes=1_000)
    for _ in range(4):
        gif.append(rng.integers(0, 256, size=(64, 64, 3), dtype=np.uint8))
    with pytest.raises(IiwaMjError):
        gif.close()
    assert not path.exists()
