"""The teleop frames: the VR (WebXR / Vuer) world is y-up, ours (ROS / MuJoCo) z-up.

Host-side numpy: teleop runs at the operator's rate on the CPU, outside any jit. The rotation math
itself is `envs.math`'s.
"""

from __future__ import annotations

import numpy as np

# WebXR / Vuer world frame is y-up, x right, -z forward. Ours is z-up, x forward, y left (ROS/MuJoCo).
# Rows: x_zup = -z_yup, y_zup = -x_yup, z_zup = y_yup. Same matrix as OpenTeleVision's
# `grd_yup2grd_zup` (teleop/constants_vuer.py).
YUP_TO_ZUP = np.array(
    [[0.0, 0.0, -1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def yup_to_zup_pose(T: np.ndarray) -> np.ndarray:
    """Change of basis of (..., 4, 4) poses from the y-up world frame to the z-up one.

    Both the world frame and the body frame are re-expressed (C @ T @ C^-1), as OpenTeleVision does,
    so a wrist frame at identity in y-up coordinates stays identity.
    """
    return YUP_TO_ZUP @ T @ YUP_TO_ZUP.T


def yup_to_zup_points(p: np.ndarray) -> np.ndarray:
    """(..., 3) points from the y-up to the z-up world frame."""
    return p @ YUP_TO_ZUP[:3, :3].T
