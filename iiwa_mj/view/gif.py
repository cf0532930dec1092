"""Looping GIFs of a run: which recorded state each frame shows, one palette for all frames, and the writer.

:class:`GifWriter` reduces each frame to a palette image as it arrives and
writes the file with Pillow on :meth:`GifWriter.close`, thinning the frames
until the file fits its size limit.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.record import RunRecord

logger = logging.getLogger(__name__)

MAX_GIF_BYTES = 4 * 1024 * 1024
"""Every GIF is kept under 4 MiB."""


def frame_states(record: RunRecord, fps: float, speedup: float, max_frames: int) -> tuple[np.ndarray, float]:
    """Which recorded state each GIF frame shows.

    Frame ``j`` shows simulated time ``j * speedup / fps``, as the last tick at
    or before it; the last frame is always the final state (``record.ticks``).

    Args:
        record: The run.
        fps: Frames per second of GIF.
        speedup: Simulated seconds per GIF second.
        max_frames: Most frames (at least 2); the speed-up grows to fit a long run.

    Returns:
        The state indices, (F,), and the speed-up used.
    """
    start = float(record.t[0]) if record.ticks else float(record.final_t)
    duration = max(float(record.final_t) - start, 0.0)
    step = speedup / fps
    if duration / step + 1 > max_frames:
        step = duration / (max_frames - 1)  # max_frames - 1 steps: the last lands on the final state
        speedup = step * fps
    # Tick times are sums of dt: compare with a nanosecond of slack.
    slack_s = 1e-9
    times = start + step * np.arange(int(np.floor((duration + slack_s) / step)) + 1) if step > 0 else np.zeros(0)
    times = times[times < float(record.final_t) - slack_s]
    states = np.searchsorted(record.t, times + slack_s, side="right") - 1
    states = np.append(np.clip(states, 0, None), record.ticks)
    return states.astype(int), speedup


def gif_palette(frames: Sequence[np.ndarray]) -> Image.Image:
    """A palette of at most 256 colours for all of ``frames`` (each (H, W, 3) uint8), by Pillow's fast octree."""
    stacked = np.concatenate([np.ascontiguousarray(f, dtype=np.uint8) for f in frames], axis=0)
    return Image.fromarray(stacked).quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


class GifWriter:
    """Collects frames and writes them as one looping GIF with Pillow, on :meth:`close`.

    Each frame is reduced to at most 256 colours as it arrives, with no
    dithering (flat-shaded renders need no more, and undithered frames
    compress well), and kept as a palette image. With ``palette`` every frame
    is mapped onto that one palette, a tenth of the cost of building one per
    frame; without it each frame gets its own (Pillow's fast octree). Pillow
    writes the palette images as they are; going through imageio would hand
    Pillow RGB frames and have it reduce every frame's colours again, which
    measured 3.4 times slower for the same file. If the file comes out over
    ``max_bytes``, every other frame is dropped (the kept ones shown twice as
    long) and it is written again, until it fits.

    Args:
        path: The GIF to write.
        fps: Frame rate [frames/s].
        max_bytes: Largest file accepted [bytes].
        palette: The colours of every frame (:func:`gif_palette`), or None
            for a palette per frame.
    """

    def __init__(
        self, path: Path, fps: float, max_bytes: int = MAX_GIF_BYTES, palette: Image.Image | None = None
    ) -> None:
        self.path = Path(path)
        self.max_bytes = max_bytes
        self._delay_ms = 1000.0 / fps
        self._palette = palette
        self._frames: list[Image.Image] = []
        self._durations_ms: list[float] = []
        self._closed = False
        self.frames_written = 0

    def append(self, frame: np.ndarray, hold_s: float = 0.0) -> None:
        """Adds ``frame`` (H, W, 3) uint8, shown one frame time plus ``hold_s``; the array is not kept."""
        if self._closed:
            raise RuntimeError(f"GIF writer for {self.path} is closed")
        image = Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8))
        if self._palette is not None:
            reduced = image.quantize(palette=self._palette, dither=Image.Dither.NONE)
        else:
            reduced = image.quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        self._frames.append(reduced)
        self._durations_ms.append(self._delay_ms + 1000.0 * hold_s)

    def __len__(self) -> int:
        return len(self._frames)

    def close(self) -> None:
        """Writes the file (once); later calls do nothing.

        Raises:
            IiwaMjError: If even two frames do not fit in ``max_bytes``.
        """
        if self._closed:
            return
        self._closed = True
        frames, durations = self._frames, self._durations_ms
        self._frames, self._durations_ms = [], []
        while frames:
            # GIF stores delays in hundredths of a second; round, not truncate.
            delays = [max(20, int(round(d / 10.0)) * 10) for d in durations]
            frames[0].save(self.path, format="GIF", save_all=True, append_images=frames[1:], duration=delays, loop=0)
            size = self.path.stat().st_size
            if size <= self.max_bytes:
                self.frames_written = len(frames)
                return
            if len(frames) <= 2:
                self.path.unlink(missing_ok=True)
                raise IiwaMjError(
                    f"{self.path.name}: {size} bytes in 2 frames, over {self.max_bytes}; use a smaller frame"
                )
            logger.warning(
                "%s: %d bytes in %d frames, over %d: halving the frames", self.path, size, len(frames), self.max_bytes
            )
            keep = list(range(0, len(frames) - 1, 2)) + [len(frames) - 1]
            merged = [sum(durations[i:j]) for i, j in zip(keep[:-1], keep[1:], strict=True)] + [durations[-1]]
            frames, durations = [frames[i] for i in keep], merged

    def __enter__(self) -> GifWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
