"""What every filter of pose and scales holds: the state vector, and the pose and scales read from it."""

from __future__ import annotations

import numpy as np

from nlmpc_mj.drive import NOMINAL_SCALES


class PoseAndScales:
    """A filter's state ``x`` = [x, y, theta, the estimated scales], and which of (sL, sR, sB) are estimated."""

    x: np.ndarray
    estimated: list[int]
    """Indices into (sL, sR, sB) of the parameters estimated, in the state's order."""

    @property
    def scales(self) -> np.ndarray:
        """(sL, sR, sB): the estimates, and 1 (nominal) for those not estimated."""
        scales = NOMINAL_SCALES.copy()
        scales[self.estimated] = self.x[3:]
        return scales

    @property
    def pose(self) -> np.ndarray:
        """The pose estimate [x, y, theta]."""
        return self.x[:3].copy()
