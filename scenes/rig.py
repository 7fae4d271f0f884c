"""The vehicle rig: intrinsics and camera poses (OpenCV convention) from a RigSpec."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rangescale.camera import PinholeCamera, StereoRig
from scenes.spec import RigSpec

#: OpenCV camera (x right, y down, looking down +z) to OpenGL camera (looking down -z).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class VehicleRig:
    """A rectified stereo rig placed in the world (z up, y forward).

    Attributes
    ----------
    stereo : rangescale.camera.StereoRig
    left_pose, right_pose : (4, 4) ndarray
        Camera-to-world transforms in the OpenCV convention.
    """

    stereo: StereoRig
    left_pose: NDArray[np.float64]
    right_pose: NDArray[np.float64]

    @property
    def camera(self) -> PinholeCamera:
        return self.stereo.camera

    @property
    def height(self) -> float:
        """Height of the left camera centre above the datum ``z = 0``, metres."""
        return float(self.left_pose[2, 3])

    def ground_point(self, range_m: float, bearing_deg: float, *, height: float = 0.0,
                     relief: Callable[[float, float], float] | None = None,
                     iterations: int = 4) -> NDArray[np.float64] | None:
        """The world point ``height`` metres above the ground, ``range_m`` from the left
        camera centre, on the bearing ``bearing_deg``.

        Parameters
        ----------
        range_m : float
            Distance from the left camera centre to the point, metres.
        bearing_deg : float
            Direction in the ground plane, about the point below the left camera: 0 is
            straight ahead (+y), positive to the right (+x).
        height : float, optional
            Height of the point above the ground (for example an object's axis).
        relief : callable, optional
            Ground height ``relief(x, y)`` in metres; the plane ``z = 0`` when omitted.
        iterations : int, optional
            Fixed-point rounds over the relief (the ground height under the point depends
            on where the point lands); a gentle relief converges in a few.

        Returns
        -------
        (3,) ndarray or None
            The point ``(x, y, z)``; None when ``range_m`` does not exceed the drop from
            the camera to the point (no point at that range lies on the ground).

        Notes
        -----
        With ``h`` the camera height and ``g`` the ground height under the point, the
        horizontal distance is ``d = sqrt(range_m**2 - (h - g - height)**2)`` and the
        point is ``(d sin b, d cos b, g + height)`` from the camera's foot.
        """
        # Checked here rather than with rangescale._validate: scenes takes only the
        # camera model from rangescale.
        if not (math.isfinite(range_m) and range_m > 0):
            raise ValueError(f"`range_m` must be a positive distance, got {range_m!r}")
        if int(iterations) != iterations or iterations < 1:
            raise ValueError(f"`iterations` must be a positive integer, got {iterations!r}")
        b = math.radians(bearing_deg)
        foot_x, foot_y = self.left_pose[0, 3], self.left_pose[1, 3]
        cam_h = self.height
        ground = 0.0
        for _ in range(iterations if relief is not None else 1):
            horizontal2 = range_m**2 - (cam_h - ground - height) ** 2
            if horizontal2 <= 0:
                return None
            d = math.sqrt(horizontal2)
            x, y = foot_x + d * math.sin(b), foot_y + d * math.cos(b)
            if relief is not None:
                ground = float(relief(x, y))
        return np.array([x, y, ground + height])

    def in_view(self, points: NDArray, *, margin: float = 0.0,
                right: bool = False) -> NDArray[np.bool_]:
        """Whether world points ``(N, 3)`` project inside the image, ``margin`` pixels
        clear of its border: ``margin <= u < width - margin`` and the same for v.
        Points behind the camera are out of view. Returns ``(N,)`` bool."""
        uv = self.project(points, right)
        cam = self.camera
        with np.errstate(invalid="ignore"):
            return (np.isfinite(uv).all(axis=1)
                    & (uv[:, 0] >= margin) & (uv[:, 0] < cam.width - margin)
                    & (uv[:, 1] >= margin) & (uv[:, 1] < cam.height - margin))

    def world_to_camera(self, points: NDArray, right: bool = False) -> NDArray[np.float64]:
        """World points ``(N, 3)`` in the (left or right) OpenCV camera frame."""
        pose = self.right_pose if right else self.left_pose
        p = np.asarray(points, dtype=np.float64)
        return (p - pose[:3, 3]) @ pose[:3, :3]

    def project(self, points: NDArray, right: bool = False) -> NDArray[np.float64]:
        """World points ``(N, 3)`` to pixel coordinates ``(N, 2)`` as (u, v)."""
        return self.camera.project(self.world_to_camera(points, right))

    def gl_pose(self, right: bool = False) -> NDArray[np.float64]:
        """The camera pose as pyrender wants it (OpenGL axes), converted here once."""
        return (self.right_pose if right else self.left_pose) @ CV_TO_GL


def build_rig(spec: RigSpec) -> VehicleRig:
    """Intrinsics (principal point at the image centre) and poses for ``spec``."""
    cam = PinholeCamera(spec.fx, spec.fx, (spec.width - 1) / 2, (spec.height_px - 1) / 2,
                        spec.width, spec.height_px)
    t = math.radians(spec.tilt_deg)
    x_c = np.array([1.0, 0.0, 0.0])
    z_c = np.array([0.0, math.cos(t), -math.sin(t)])
    y_c = np.cross(z_c, x_c)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x_c, y_c, z_c], axis=1)
    pose[:3, 3] = [0.0, 0.0, spec.height]
    right = pose.copy()
    right[:3, 3] += spec.baseline * x_c
    return VehicleRig(StereoRig(cam, spec.baseline), pose, right)
