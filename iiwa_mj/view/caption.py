"""The caption burnt into each frame: time, tip error and the Jacobians' condition numbers, white on a dark band.

The text is drawn with Pillow in matplotlib's own copy of DejaVu Sans Mono
(no system font needed), shrunk to fit the frame's width.
"""

from __future__ import annotations

import functools
import os

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from iiwa_mj.view.metrics import Manipulability


@functools.lru_cache(maxsize=4)
def _caption_font(size_px: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    try:
        import matplotlib

        path = os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSansMono.ttf")
        return ImageFont.truetype(path, size_px)
    except (ImportError, OSError):
        return ImageFont.load_default()


def burn_caption(frame: np.ndarray, text: str) -> None:
    """Writes ``text`` in white on a darkened band across the top of ``frame``, in place.

    Args:
        frame: RGB image, (H, W, 3) uint8.
        text: One line.
    """
    # DejaVu Sans Mono advances 0.6 em a character: shrink the font to fit the width.
    size_px = max(8, min(frame.shape[0] // 26, int(frame.shape[1] / (0.62 * max(len(text), 1) + 1))))
    band_px = min(frame.shape[0], int(size_px * 1.7))
    band = frame[:band_px]
    band[:] = (band.astype(np.uint16) * 2 // 5).astype(np.uint8)
    image = Image.fromarray(band)
    ImageDraw.Draw(image).text(
        (size_px // 2, (band_px - size_px) // 2 - 1), text, font=_caption_font(size_px), fill=(255, 255, 255)
    )
    band[:] = np.asarray(image)


def caption_text(t_s: float, error_m: float, linear: Manipulability, angular: Manipulability) -> str:
    """The caption of a state at time ``t_s`` [s] with tip error ``error_m`` [m] and these manipulabilities."""
    return (
        f"t {t_s:5.2f} s  error {_format_mm(error_m)} mm  "
        f"cond Jp {_format_number(linear.condition_number)}  Jr {_format_number(angular.condition_number)}"
    )


def _format_mm(error_m: float) -> str:
    mm = error_m * 1e3
    if mm >= 100:
        return f"{mm:.0f}"
    if mm >= 10:
        return f"{mm:.1f}"
    return f"{mm:.2f}"


def _format_number(value: float) -> str:
    return "inf" if not np.isfinite(value) else f"{value:.2f}"
