"""Orientation geometry: unit quaternions and the sphere manifold S^d (thesis §2.1.1, §2.3).

* :mod:`.quaternion` -- ``[w, x, y, z]`` algebra, conversions (matrix, rpy, axis-angle,
  xyzw order), the H(eps) maps between quaternion derivatives and world-frame angular
  velocity, and the double cover (q ~ -q): hemisphere alignment, short-way Log.
* :mod:`.sphere` -- pure S^d geometry: Exp, Log, distance, parallel transport.
"""

from . import quaternion, sphere

__all__ = ["quaternion", "sphere"]
