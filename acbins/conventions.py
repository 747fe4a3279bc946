"""The conventions of acbins, written down once (see DESIGN.md, "Conventions").

Every other module imports these names; nothing re-derives them inline. :func:`record` gives the
JSON-serialisable description that is stored with every dataset.

Frames
------
* Grasp frame (Acronym, Franka Panda): origin at the gripper base, +z is the approach direction,
  x the closing direction, the point between the fingertips is ``FINGERTIP_OFFSET`` along +z.
* Object frame: the mesh frame after Acronym's ``object/scale`` is applied; never re-centred.
* Camera frame: OpenCV (x right, y down, z forward). ``camera_pose`` maps camera to object
  coordinates, ``p_obj = camera_pose @ p_cam``; a camera-frame grasp is
  ``inv(camera_pose) @ G_obj``. pyrender's OpenGL camera is ``camera_pose @ OPENCV_TO_OPENGL``.
* Approach vector: third column of the camera-frame grasp rotation. Pitch
  ``arccos(clip(a_z, -1, 1))`` in [0, pi]; yaw ``atan2(a_y, a_x) mod 2 pi`` in [0, 2 pi)
  (the GoNet paper's equation; CAPGrasp uses ``atan2 + pi``, a half-turn shift).
* Poses stored as 7 numbers: translation (m), then the unit quaternion w, x, y, z with w >= 0.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

# --- grasp frame (Acronym / Franka Panda) -----------------------------------------------------
GRIPPER = "panda"
APPROACH_AXIS = 2  # column of the grasp rotation that is the approach direction (+z)
CLOSING_AXIS = 0  # column that is the closing direction (x)
FINGERTIP_OFFSET = 0.1034  # m from the gripper base to the point between the fingertips, along +z
MAX_OPENING = 0.08  # m, full opening of the Panda gripper (0.04 per finger)

# 6-DOF GraspNet's panda control points (grasp frame, m): the base twice, then the two finger
# bases and the two fingertips. Used by the reconstruction loss and the evaluator input.
CONTROL_POINTS = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.05268743, -5.996e-05, 0.07527314],
        [-0.05268743, 5.996e-05, 0.07527314],
        [0.05268743, -5.996e-05, 0.10527314],
        [-0.05268743, 5.996e-05, 0.10527314],
    ],
    dtype=np.float64,
)

# --- camera frame ------------------------------------------------------------------------------
CAMERA_AXES = "opencv"  # x right, y down, z forward into the scene
# Right-multiply an OpenCV camera pose by this to get the OpenGL/pyrender camera pose.
OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])

# Acronym's renderer: 400 x 400 pixels, vertical field of view 30 degrees.
DEFAULT_WIDTH = 400
DEFAULT_HEIGHT = 400
DEFAULT_YFOV_DEG = 30.0
DEFAULT_DISTANCE = (0.7, 0.9)  # m, camera distance from the aim point, drawn uniformly
DEFAULT_ZNEAR = 0.001  # m, as in Acronym's render script

# --- dataset defaults (the GoNet paper) --------------------------------------------------------
DEFAULT_VIEWS = 100
DEFAULT_GRASPS = 1000
DEFAULT_POINTS = 1024

# --- bins ---------------------------------------------------------------------------------------
PITCH_DEFINITION = "arccos(clip(a_z, -1, 1)) in [0, pi]"
YAW_DEFINITION = "atan2(a_y, a_x) mod 2pi in [0, 2pi)"
YAW_CONVENTION = "atan2_mod_2pi"  # CAPGrasp's would be "atan2_plus_pi"
BIN_INDEX = "c_pitch * ny + c_yaw"
# The paper's resolutions as (ny yaw bins, np pitch bins), and its 16 x 8 ground-truth bins.
PAPER_RESOLUTIONS = ((4, 1), (4, 2), (8, 1), (8, 4), (16, 1), (16, 8))
GROUND_TRUTH_RESOLUTION = (16, 8)
# GoNet's real-world resolution (8 yaw x 4 pitch): every command's --ny/--np default.
DEFAULT_RESOLUTION = (8, 4)

QUATERNION_ORDER = "wxyz"


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an OpenCV camera, in pixels. Pixel (u, v) has its centre at
    (u + 0.5, v + 0.5)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(
        cls,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        yfov_deg: float = DEFAULT_YFOV_DEG,
    ) -> Intrinsics:
        """Square pixels and a centred principal point, from the vertical field of view."""
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width} x {height}")
        if not 0.0 < yfov_deg < 180.0:
            raise ValueError(f"vertical field of view must be in (0, 180) degrees, got {yfov_deg}")
        f = (height / 2.0) / math.tan(math.radians(yfov_deg) / 2.0)
        return cls(int(width), int(height), f, f, width / 2.0, height / 2.0)

    @property
    def matrix(self) -> np.ndarray:
        """The 3 x 3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def as_dict(self) -> dict:
        return asdict(self)


def record() -> dict:
    """The conventions as a JSON-serialisable dict, stored in every dataset's attributes."""
    return {
        "gripper": GRIPPER,
        "grasp_frame": "origin at gripper base; +z approach; x closing",
        "fingertip_offset_m": FINGERTIP_OFFSET,
        "max_opening_m": MAX_OPENING,
        "object_frame": "mesh frame after object/scale; never re-centred",
        "camera_axes": CAMERA_AXES,
        "camera_pose": "p_obj = camera_pose @ p_cam (camera pose in the object frame)",
        "camera_grasp": "inv(camera_pose) @ G_obj",
        "pixel_centre": "u + 0.5, v + 0.5",
        "approach_vector": "third column of the camera-frame grasp rotation",
        "pitch": PITCH_DEFINITION,
        "yaw": YAW_DEFINITION,
        "yaw_convention": YAW_CONVENTION,
        "yaw_edge_cases": "signed zeros as +0; at the poles yaw is 0; yaw < 2pi (seam: last bin)",
        "bin_index": BIN_INDEX,
        "quaternion_order": QUATERNION_ORDER,
        "control_points_m": CONTROL_POINTS.tolist(),
        "units": "metres, radians",
    }
