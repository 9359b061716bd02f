"""The paper's analytic feedback laws for stabilising a setpoint: Samson (9)-(10), Astolfi (11)."""

from __future__ import annotations

import numpy as np

from nlmpc_mj.config.schema import AstolfiConfig, FeedbackLawOptions, SamsonConfig
from nlmpc_mj.references import Setpoint


def setpoint_error(state: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """The state in the setpoint's frame: [x1, x2, theta] with the setpoint at the origin."""
    dx, dy = state[0] - pose[0], state[1] - pose[1]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy, state[2] - pose[2]])


class _FeedbackLaw:
    """A continuous-time law sampled every ``dt`` [s]; optionally saturated to the input bounds."""

    def __init__(self, cfg: FeedbackLawOptions, reference: Setpoint) -> None:
        self.cfg = cfg
        self.dt = float(cfg.dt)
        self.pose = np.asarray(reference.pose, dtype=float)
        self.lo = np.array(cfg.input_lower)
        self.hi = np.array(cfg.input_upper)

    def compute(self, t: float, state: np.ndarray) -> tuple[np.ndarray, None]:
        command = self.law(t, setpoint_error(state, self.pose))
        if self.cfg.saturate:
            command = np.clip(command, self.lo, self.hi)
        return command, None

    def law(self, t: float, e: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class Samson(_FeedbackLaw):
    """Samson's time-varying feedback with f(y, t) = y sin t, gains ``k1``, ``k2`` (:class:`SamsonConfig`).

    With x = x1 cos th + x2 sin th, y = -x1 sin th + x2 cos th, z = th + y sin t:
    w = -k2 z - y cos t, u = -k1 x + sin(t) z w. V = (x^2 + y^2 + z^2)/2 gives V' = -k1 x^2 - k2 z^2.
    """

    cfg: SamsonConfig

    def __init__(self, cfg: SamsonConfig, reference: Setpoint) -> None:
        super().__init__(cfg, reference)

    def law(self, t: float, e: np.ndarray) -> np.ndarray:
        x1, x2, th = e
        x = x1 * np.cos(th) + x2 * np.sin(th)
        y = -x1 * np.sin(th) + x2 * np.cos(th)
        z = th + y * np.sin(t)
        w = -self.cfg.k2 * z - y * np.cos(t)
        u = -self.cfg.k1 * x + np.sin(t) * z * w
        return np.array([u, w])


class Astolfi(_FeedbackLaw):
    """Astolfi's discontinuous feedback u = -k x1 / cos th, w = p2 x2 / x1 + p3 th.

    Its closed loop in (x2/x1, th) has the matrix [[k, -k], [p2, p3]]. The law is singular at
    x1 = 0 and cos th = 0; there the divisors are kept a tiny distance from zero, keeping their sign.
    """

    cfg: AstolfiConfig

    def __init__(self, cfg: AstolfiConfig, reference: Setpoint) -> None:
        super().__init__(cfg, reference)

    def law(self, t: float, e: np.ndarray) -> np.ndarray:
        x1, x2, th = e
        u = -self.cfg.k * x1 / _away_from_zero(np.cos(th))
        w = self.cfg.p2 * x2 / _away_from_zero(x1) + self.cfg.p3 * th
        return np.array([u, w])


def _away_from_zero(value: float, eps: float = 1e-12) -> float:
    return value if abs(value) >= eps else (eps if value >= 0 else -eps)
