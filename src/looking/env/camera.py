"""Conventional and foveal cameras: geometry, projection of 3D points, and the renderer.

A foveal camera is N co-located cameras with the same pixel count whose fields of
view halve from one scale to the next (paper section 3.2). Scale k covers, in the
camera's tangent plane (x right, y up, one unit at unit depth), the square

    [c_k - h_k, c_k + h_k] x [-h_k, h_k],   h_k = tan(fov_k / 2),
    c_0 = 0, c_k = fovea_offset * h_0 for k >= 1.

All scales are drawn by one scene update into tiles of one offscreen framebuffer,
each tile with its own (possibly off-centre) OpenGL frustum, and read back with a
single ``glReadPixels``. That is exact per-scale rendering at the cost of one render
setup, rather than N full renders or a crop of a high-resolution render (which
would need a 430 px render for a 21 px fovea at 5.6 degrees).

Normalized image coordinates: u from -1 (left edge) to 1 (right edge), v from -1
(top edge) to 1 (bottom edge), so that pixel column = (u + 1) / 2 * W and row =
(v + 1) / 2 * H, matching the arrays the renderer returns.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from looking.config import CameraConfig
from looking.errors import ConfigError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CameraGeometry:
    """Tangent-plane extent of every scale of a camera (see the module docstring)."""

    centers: np.ndarray
    """(N,) horizontal centre c_k of each scale, tangent units."""
    half_widths: np.ndarray
    """(N,) half extent h_k of each scale, tangent units."""
    resolution: int
    """Pixels along each side of every scale."""

    @classmethod
    def from_config(cls, cfg: CameraConfig) -> CameraGeometry:
        """Geometry of the camera ``cfg`` describes."""
        half = np.array([math.tan(math.radians(f) / 2.0) for f in cfg.scale_fovs_deg()])
        centers = np.zeros_like(half)
        centers[1:] = cfg.fovea_offset * half[0]
        return cls(centers=centers, half_widths=half, resolution=cfg.resolution)

    @property
    def num_scales(self) -> int:
        """Number of scales N."""
        return len(self.half_widths)

    def project(self, cam_pos: np.ndarray, cam_xmat: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points into every scale.

        Args:
            cam_pos: (3,) camera position in the world (MuJoCo ``cam_xpos``).
            cam_xmat: (3, 3) or (9,) camera orientation (``cam_xmat``; columns are the
                camera's x right, y up and z backward axes).
            points: (P, 3) world points, metres.

        Returns:
            uv: (N, P, 2) normalized image coordinates (u right, v down) per scale.
            visible: (N, P) bool, the point is in front of the camera and inside the
                scale's image (|u| <= 1 and |v| <= 1). Occlusion is not considered.
        """
        rot = np.asarray(cam_xmat, dtype=float).reshape(3, 3)
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        local = (pts - np.asarray(cam_pos, dtype=float)) @ rot  # (P, 3) in camera axes
        depth = -local[:, 2]
        safe = np.where(np.abs(depth) > 1e-9, depth, 1e-9)
        tx, ty = local[:, 0] / safe, local[:, 1] / safe
        u = (tx[None, :] - self.centers[:, None]) / self.half_widths[:, None]
        v = -ty[None, :] / self.half_widths[:, None]
        uv = np.stack([u, v], axis=-1)
        visible = (depth[None, :] > 0) & (np.abs(u) <= 1.0) & (np.abs(v) <= 1.0)
        return uv, visible


def _gl_context_class() -> type:
    """The GL context class for ``MUJOCO_GL`` (egl by default), chosen at call time.

    ``mujoco.GLContext`` is fixed when mujoco is first imported; a program that imported
    mujoco before ``looking`` (so before we set ``MUJOCO_GL=egl``) would otherwise get
    GLFW, which needs a display.
    """
    backend = os.environ.setdefault("MUJOCO_GL", "egl").lower()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend == "glfw":
        from mujoco.glfw import GLContext
    else:
        raise ConfigError(f"MUJOCO_GL={backend!r} is not supported; use egl, osmesa or glfw")
    return GLContext


def gl_renderer_string() -> str:
    """The active OpenGL ``GL_RENDERER`` (e.g. 'llvmpipe ...' for Mesa's software path).

    Needs a current GL context (create a :class:`SceneRenderer` first).
    """
    try:
        from OpenGL import GL

        value = GL.glGetString(GL.GL_RENDERER)
        return value.decode() if isinstance(value, bytes) else str(value)
    except Exception as exc:  # PyOpenGL missing or no context: say so, do not fail
        return f"unknown ({type(exc).__name__}: {exc})"


def gpu_present() -> bool:
    """Whether this machine has an NVIDIA GPU driver loaded (``/proc/driver/nvidia/gpus`` lists
    one, or a ``/dev/nvidia0`` device exists), without importing a GPU library."""
    gpus = Path("/proc/driver/nvidia/gpus")
    return Path("/dev/nvidia0").exists() or (gpus.is_dir() and any(gpus.iterdir()))


class SceneRenderer:
    """Offscreen renderer for one model: tiled multi-scale views and free views.

    Owns a GL context, a MuJoCo render context and a scene. Not thread-safe; create
    one per environment. The context is current only during a call (``as_current``), so
    successive calls may come from different threads.
    """

    _logged_renderer = False

    def __init__(self, model: mujoco.MjModel, max_geom: int = 2000) -> None:
        self.model = model
        width, height = model.vis.global_.offwidth, model.vis.global_.offheight
        self._gl = _gl_context_class()(width, height)
        with self._gl.as_current():
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
            self.gl_renderer = gl_renderer_string()
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._pert = mujoco.MjvPerturb()
        self.max_width, self.max_height = width, height
        if not SceneRenderer._logged_renderer:  # once per process
            SceneRenderer._logged_renderer = True
            # Software rendering is what a CPU machine has; only beside a GPU is it a fallback
            # the user should see (EGL found no GPU driver, say).
            software = any(name in self.gl_renderer.lower() for name in ("llvmpipe", "softpipe"))
            log.log(
                logging.WARNING if software and gpu_present() else logging.INFO,
                "MuJoCo renders with MUJOCO_GL=%s, GL_RENDERER=%s",
                os.environ.get("MUJOCO_GL"),
                self.gl_renderer,
            )

    def _update(self, data: mujoco.MjData, camera_id: int, option: mujoco.MjvOption) -> None:
        self._cam.fixedcamid = camera_id
        mujoco.mjv_updateScene(self.model, data, option, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)

    def render_scales(
        self,
        data: mujoco.MjData,
        camera_id: int,
        geometry: CameraGeometry,
        option: mujoco.MjvOption,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """Render every scale of ``geometry`` from camera ``camera_id``.

        Returns (N, R, R, 3) uint8, widest scale first, rows top to bottom.
        """
        n, res = geometry.num_scales, geometry.resolution
        if n * res > self.max_width or res > self.max_height:
            raise ConfigError(f"{n} scales of {res} px do not fit the {self.max_width}x{self.max_height} offscreen buffer")
        with self._gl.as_current():
            return self._render_tiles(data, camera_id, geometry, option, out)

    def _render_tiles(
        self, data: mujoco.MjData, camera_id: int, geometry: CameraGeometry, option: mujoco.MjvOption, out: np.ndarray | None
    ) -> np.ndarray:
        n, res = geometry.num_scales, geometry.resolution
        self._update(data, camera_id, option)
        cams = self._scene.camera
        near = cams[0].frustum_near
        for k in range(n):
            for cam in cams:
                cam.frustum_center = near * geometry.centers[k]
                cam.frustum_top = near * geometry.half_widths[k]
                cam.frustum_bottom = -near * geometry.half_widths[k]
            mujoco.mjr_render(mujoco.MjrRect(k * res, 0, res, res), self._scene, self._con)
        strip = np.empty((res, n * res, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(strip, None, mujoco.MjrRect(0, 0, n * res, res), self._con)
        # GL rows run bottom-up; tiles sit side by side along the width.
        tiles = strip[::-1].reshape(res, n, res, 3).transpose(1, 0, 2, 3)
        if out is None:
            return np.ascontiguousarray(tiles)
        np.copyto(out, tiles)
        return out

    def render_view(self, data: mujoco.MjData, camera_id: int, width: int, height: int, option: mujoco.MjvOption) -> np.ndarray:
        """Render one ordinary view (e.g. the third-person camera); (H, W, 3) uint8."""
        if width > self.max_width or height > self.max_height:
            raise ConfigError(f"{width}x{height} does not fit the {self.max_width}x{self.max_height} offscreen buffer")
        with self._gl.as_current():
            self._update(data, camera_id, option)
            rect = mujoco.MjrRect(0, 0, width, height)
            mujoco.mjr_render(rect, self._scene, self._con)
            img = np.empty((height, width, 3), dtype=np.uint8)
            mujoco.mjr_readPixels(img, None, rect, self._con)
        return np.ascontiguousarray(img[::-1])

    def close(self) -> None:
        """Free the GL resources (idempotent)."""
        if self._gl is not None:
            with self._gl.as_current():
                self._con.free()
            self._gl.free()
            self._gl = None

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass
