"""The vehicle rig: intrinsics and camera poses (OpenCV convention) from a RigSpec."""

from __future__ import annotations

import math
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
