"""Image composition for the render mode, figures and videos: nested foveal views,
side-by-side strips, the video frame.

Pure numpy on uint8 arrays; imports no training code and no renderer. It lives beside the
environment because the environment's ``render()`` composes its frame with it, and the
analysis figures import it from here (analysis depends on env, never the reverse).
"""

from __future__ import annotations

import numpy as np

from looking.env.camera import CameraGeometry


def upsample(image: np.ndarray, size: int) -> np.ndarray:
    """Nearest-neighbour resize of an (H, W, 3) image to (size, size, 3)."""
    h, w = image.shape[:2]
    rows = np.minimum((np.arange(size) * h) // size, h - 1)
    cols = np.minimum((np.arange(size) * w) // size, w - 1)
    return image[rows][:, cols]


def side_by_side(scales: np.ndarray, size: int, gap: int = 4) -> np.ndarray:
    """(N, R, R, 3) scales upsampled to ``size`` and laid out in a row with white gaps."""
    n = scales.shape[0]
    out = np.full((size, n * size + (n - 1) * gap, 3), 255, dtype=np.uint8)
    for k in range(n):
        out[:, k * (size + gap) : k * (size + gap) + size] = upsample(scales[k], size)
    return out


def nested(scales: np.ndarray, geometry: CameraGeometry, size: int, outline: bool = True) -> np.ndarray:
    """The scales pasted at their true relative size and place within the widest one.

    Shows what the foveal camera sees as one image whose resolution grows towards
    the fovea (paper figure 1c). Narrower scales are drawn on top, each with a thin
    outline so the nesting is visible.
    """
    canvas = upsample(scales[0], size).copy()
    h0 = geometry.half_widths[0]
    for k in range(1, scales.shape[0]):
        side = max(1, int(round(size * geometry.half_widths[k] / h0)))
        cx = (geometry.centers[k] / h0 + 1.0) / 2.0 * size
        x0, y0 = int(round(cx - side / 2)), int(round(size / 2 - side / 2))
        tile = upsample(scales[k], side)
        # Clip to the canvas: an off-centre fovea may stick out of the wide view.
        xs, ys = max(0, x0), max(0, y0)
        xe, ye = min(size, x0 + side), min(size, y0 + side)
        if xe <= xs or ye <= ys:
            continue
        canvas[ys:ye, xs:xe] = tile[ys - y0 : ye - y0, xs - x0 : xe - x0]
        if outline:
            canvas[ys:ye, [xs, xe - 1]] = 255
            canvas[[ys, ye - 1], xs:xe] = 255
    return canvas


def composite_frame(overview: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """A video frame: the third-person view above a strip of the agent's scales."""
    width = overview.shape[1]
    n = scales.shape[0]
    gap = 4
    size = max(8, (width - (n - 1) * gap) // n)
    strip = side_by_side(scales, size, gap)
    pad = np.full((size, width, 3), 255, dtype=np.uint8)
    pad[:, : strip.shape[1]] = strip[:, :width]
    return np.concatenate([overview, np.full((gap, width, 3), 255, np.uint8), pad], axis=0)
