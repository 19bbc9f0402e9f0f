"""The Kinect v1's depth noise as the cells that reason about measurements need it.

Nguyen, Izadi & Lovell, "Modeling Kinect Sensor Noise for Improved 3D Reconstruction and
Tracking", 3DIMPVT 2012: the axial (depth) noise of a surface seen head-on grows with the
square of its range. The simulator's full model (with the incidence angle) is
``cells.sim.kinect_model``; this is the part a consumer of real data can use.
"""

from __future__ import annotations

import numpy as np


def axial_sigma(z: np.ndarray | float) -> np.ndarray | float:
    """Axial noise (m, one standard deviation) at range ``z`` (m), small incidence."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2
