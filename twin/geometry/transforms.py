"""Rotations and rigid transforms in the conventions of this project (pure numpy).

Conventions:
    * ``R``: 3×3 rotation matrix, columns are the rotated frame's axes in the reference frame,
      so ``p_a = R_a_b @ p_b``.
    * ``quat``: unit quaternion ``(w, x, y, z)`` as MuJoCo stores it; ``q`` and ``-q`` are the
      same rotation, functions returning a quaternion return the one with ``w >= 0``.
    * ``rotvec``: axis-angle vector ``theta * axis`` (rad), ``theta`` in ``[0, pi]`` on output.
    * ``pose6``: Universal Robots' pose ``[x, y, z, rx, ry, rz]`` — position in metres and a
      rotation vector; ``T``: 4×4 homogeneous transform ``[[R, p], [0, 1]]``.

Matrix → rotation vector goes through the quaternion (Shepperd's method picks the largest of
``w, x, y, z`` to divide by) and ``theta = 2 atan2(|v|, w)``, which stays accurate at
``theta`` near 0 and near ``pi`` where the textbook ``acos((tr R - 1) / 2)`` loses digits.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.errors import UsageError

FloatArray = NDArray[np.float64]

_SMALL_ANGLE = 1e-8  # rad; below this the series expansions are exact to double precision


def _vector(value: ArrayLike, size: int, name: str) -> FloatArray:
    """Return ``value`` as a finite float vector of ``size`` elements or raise `UsageError`."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (size,):
        raise UsageError(f"{name} must have shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise UsageError(f"{name} must contain finite numbers, got {arr.tolist()}")
    return arr


def _matrix(value: ArrayLike, size: int, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (size, size):
        raise UsageError(f"{name} must have shape ({size}, {size}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise UsageError(f"{name} must contain finite numbers")
    return arr


def _rotation(value: ArrayLike, name: str = "R") -> FloatArray:
    """A 3×3 matrix that is a rotation to within 1e-6 (orthonormal, det +1)."""
    R = _matrix(value, 3, name)
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0.0:
        raise UsageError(f"{name} must be a rotation matrix (orthonormal, det +1)")
    return R


def skew(v: ArrayLike) -> FloatArray:
    """The cross-product matrix ``[v]x`` with ``[v]x @ u == cross(v, u)``."""
    x, y, z = _vector(v, 3, "v")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotvec_to_matrix(rotvec: ArrayLike) -> FloatArray:
    """Rodrigues: ``R = I + sin(t)/t K + (1 - cos(t))/t^2 K^2`` with ``K = [rotvec]x``."""
    r = _vector(rotvec, 3, "rotvec")
    theta = float(np.linalg.norm(r))
    K = skew(r)
    if theta < _SMALL_ANGLE:
        return np.eye(3) + K + 0.5 * (K @ K)
    return np.eye(3) + (np.sin(theta) / theta) * K + ((1.0 - np.cos(theta)) / theta**2) * (K @ K)


def quat_to_matrix(quat: ArrayLike) -> FloatArray:
    """Rotation matrix of a quaternion ``(w, x, y, z)``; the input is normalised first."""
    q = _vector(quat, 4, "quat")
    n = float(np.linalg.norm(q))
    if n < 1e-9:
        raise UsageError("quat must be non-zero (w, x, y, z); got a zero-length quaternion")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: ArrayLike) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix (Shepperd)."""
    M = _rotation(R)
    tr = float(np.trace(M))
    diag = np.diag(M)
    k = int(np.argmax([tr, *diag]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([0.25 * s, (M[2, 1] - M[1, 2]) / s, (M[0, 2] - M[2, 0]) / s,
                      (M[1, 0] - M[0, 1]) / s])
    else:
        i = k - 1
        j, m = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + M[i, i] - M[j, j] - M[m, m], 0.0))
        q = np.empty(4)
        q[0] = (M[m, j] - M[j, m]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (M[j, i] + M[i, j]) / s
        q[1 + m] = (M[m, i] + M[i, m]) / s
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def quat_to_rotvec(quat: ArrayLike) -> FloatArray:
    """Rotation vector of ``(w, x, y, z)``: ``theta = 2 atan2(|v|, |w|)`` in ``[0, pi]``."""
    q = _vector(quat, 4, "quat")
    n = float(np.linalg.norm(q))
    if n < 1e-9:
        raise UsageError("quat must be non-zero (w, x, y, z); got a zero-length quaternion")
    q = q / n
    if q[0] < 0.0:
        q = -q
    v = q[1:]
    s = float(np.linalg.norm(v))
    if s < _SMALL_ANGLE:
        return 2.0 * v  # sin(t/2) ~ t/2
    theta = 2.0 * np.arctan2(s, q[0])
    return (theta / s) * v


def rotvec_to_quat(rotvec: ArrayLike) -> FloatArray:
    """``(cos(t/2), sin(t/2) * axis)`` with ``w >= 0`` (angles above pi are wrapped)."""
    r = _vector(rotvec, 3, "rotvec")
    theta = float(np.linalg.norm(r))
    if theta < _SMALL_ANGLE:
        q = np.array([1.0, *(0.5 * r)])
    else:
        q = np.array([np.cos(0.5 * theta), *(np.sin(0.5 * theta) / theta * r)])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def matrix_to_rotvec(R: ArrayLike) -> FloatArray:
    """Rotation vector (angle in ``[0, pi]``) of a rotation matrix, robust near 0 and pi."""
    return quat_to_rotvec(matrix_to_quat(R))


def pose_to_T(pose6: ArrayLike) -> FloatArray:
    """4×4 transform of a UR pose ``[x, y, z, rx, ry, rz]`` (m, rotation vector in rad)."""
    p = _vector(pose6, 6, "pose6")
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix(p[3:])
    T[:3, 3] = p[:3]
    return T


def T_to_pose(T: ArrayLike) -> FloatArray:
    """UR pose ``[x, y, z, rx, ry, rz]`` of a 4×4 transform; rotation angle in ``[0, pi]``."""
    M = _matrix(T, 4, "T")
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise UsageError(f"T's last row must be [0, 0, 0, 1], got {M[3].tolist()}")
    return np.concatenate([M[:3, 3], matrix_to_rotvec(M[:3, :3])])


def make_T(R: ArrayLike, p: ArrayLike) -> FloatArray:
    """``[[R, p], [0, 1]]`` from a rotation matrix and a translation (m)."""
    T = np.eye(4)
    T[:3, :3] = _rotation(R)
    T[:3, 3] = _vector(p, 3, "p")
    return T


def orientation_error(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Angle (rad, ``[0, pi]``) of the rotation taking frame a to frame b, ``R_a^T R_b``."""
    A = _rotation(R_a, "R_a")
    B = _rotation(R_b, "R_b")
    q = matrix_to_quat(A.T @ B)
    return float(2.0 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0])))
