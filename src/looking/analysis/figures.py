"""Figures of the paper drawn from arrays (no training code, no renderer imports)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: figures are files, never windows
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from looking.env.camera import CameraGeometry  # noqa: E402
from looking.env.frames import nested, upsample  # noqa: E402
from looking.errors import make_parent  # noqa: E402


def figure1(
    scales: np.ndarray,
    geometry: CameraGeometry,
    overview: np.ndarray,
    fovs_deg: tuple[float, ...],
    path: str | Path,
    title: str = "",
) -> Path:
    """Paper figure 1: the scales side by side, nested at true size, and the scene.

    Args:
        scales: (N, R, R, 3) uint8 agent view, widest first.
        geometry: the camera's geometry (for the nesting).
        overview: (H, W, 3) uint8 third-person view.
        fovs_deg: field of view of each scale, for the labels.
        path: PNG to write (parent directories are created).
    """
    n = scales.shape[0]
    fig = plt.figure(figsize=(max(10, 2.2 * n), 8.5), dpi=100)
    grid = fig.add_gridspec(2, max(n, 2), height_ratios=[1, 2.2])
    for k in range(n):
        ax = fig.add_subplot(grid[0, k])
        ax.imshow(upsample(scales[k], 210), interpolation="nearest")
        ax.set_title(f"scale {k}: {fovs_deg[k]:.3g}°", fontsize=10)
        ax.axis("off")
    half = max(n, 2) // 2
    ax = fig.add_subplot(grid[1, :half])
    ax.imshow(nested(scales, geometry, 420), interpolation="nearest")
    ax.set_title("scales nested at their true relative size" if n > 1 else "agent view", fontsize=10)
    ax.axis("off")
    ax = fig.add_subplot(grid[1, half:])
    ax.imshow(overview)
    ax.set_title("third-person view (camera bot in red)", fontsize=10)
    ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    out = Path(path)
    make_parent(out)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(out)  # never leave a half-written figure behind
    return out


def render_figure1(
    env_cfg: object, out: str | Path, seed: int = 0, pose: tuple[float, float, float, float] | None = (0.9, 0.6, 0.45, 0.0)
) -> Path:
    """Reset an environment of ``env_cfg`` (an EnvConfig), put the camera at ``pose`` (None:
    the reset's random pose) and draw :func:`figure1` of that frame."""
    import mujoco

    from looking.env.gym import make_env

    env = make_env(env_cfg)
    try:
        env.reset(seed=seed)
        task = env.task
        if pose is not None:
            task.data.qpos[task.ids.cambot_qpos] = pose
            mujoco.mj_forward(task.model, task.data)
        scales = task.render_agent()
        overview = task.render_overview(640, 480)
        cam = env.config.camera
        title = f"{cam.kind} camera, {cam.resolution} px, renderer: {task.renderer.gl_renderer}"
        return figure1(scales, task.geometry, overview, cam.scale_fovs_deg()[: scales.shape[0]], out, title)
    finally:
        env.close()
