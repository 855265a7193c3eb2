"""Loads: the air under the membrane (pressure control or a fixed amount of gas) and voltage programs.

Fixed air (docs/model.md, paper 2.19): (p + p_atm)(V + Vc)^kappa = C, kappa = 1 isothermal, > 1 adiabatic.
Its potential Pi(V) has dPi/dV = -p, so the total potential G = F + Pi is stationary at equilibrium:
isothermal Pi = -C ln(V + Vc) + p_atm V; adiabatic Pi = -C (V + Vc)^(1-kappa) / (1 - kappa) + p_atm V.
Pressure control: Pi = -p V.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FixedAir:
    """A fixed amount of air in a chamber of volume ``chamber_volume`` (paper 2.19)."""

    content: float  # C = (p0 + p_atm)(V0 + Vc)^kappa
    chamber_volume: float
    p_atm: float = 100.0
    kappa: float = 1.0

    @classmethod
    def through(cls, p0: float, V0: float, chamber_volume: float, p_atm: float = 100.0, kappa: float = 1.0):
        """The gas line through (V0, p0): the state right after the instantaneous inflation."""
        return cls((p0 + p_atm) * (V0 + chamber_volume) ** kappa, chamber_volume, p_atm, kappa)

    def pressure(self, V):
        return self.content * (np.asarray(V) + self.chamber_volume) ** (-self.kappa) - self.p_atm

    def stiffness(self, V) -> float:
        """gamma = -dp/dV = kappa (p + p_atm) / (V + Vc) (docs/model.md: the rank-one term of the Hessian)."""
        return float(self.kappa * self.content * (V + self.chamber_volume) ** (-self.kappa - 1.0))

    def potential(self, V) -> float:
        if self.kappa == 1.0:
            return float(-self.content * np.log(V + self.chamber_volume) + self.p_atm * V)
        k = self.kappa
        return float(-self.content * (V + self.chamber_volume) ** (1.0 - k) / (1.0 - k) + self.p_atm * V)


@dataclass(frozen=True)
class Pressure:
    """Pressure control: the gauge pressure is held at ``value``."""

    value: float

    def pressure(self, V):
        return self.value + 0.0 * np.asarray(V)

    def stiffness(self, V) -> float:
        return 0.0

    def potential(self, V) -> float:
        return float(-self.value * V)


@dataclass(frozen=True)
class VoltageProgram:
    """phi(t): ``constant`` (applied at t = 0+), ``ramp`` (phi = rate t, up to phi_end), or ``table``
    (piecewise linear through ``table`` = ((t, phi), ...), held after the last point)."""

    kind: str = "constant"
    phi: float = 0.0
    rate: float = 1.0
    table: tuple = ()
    phi_end: float | None = None

    def __call__(self, t: float) -> float:
        if self.kind == "constant":
            return self.phi
        if self.kind == "ramp":
            v = self.rate * t
            return min(v, self.phi_end) if self.phi_end is not None else v
        ts = np.array([r[0] for r in self.table], dtype=float)
        ps = np.array([r[1] for r in self.table], dtype=float)
        return float(np.interp(t, ts, ps))

    def rate_at(self, t: float) -> float:
        """dphi/dt (right derivative) at t."""
        if self.kind == "constant":
            return 0.0
        if self.kind == "ramp":
            if self.phi_end is not None and self.rate * t >= self.phi_end:
                return 0.0
            return self.rate
        ts = np.array([r[0] for r in self.table], dtype=float)
        ps = np.array([r[1] for r in self.table], dtype=float)
        i = np.searchsorted(ts, t, side="right") - 1
        if i < 0 or i >= len(ts) - 1:
            return 0.0
        return float((ps[i + 1] - ps[i]) / (ts[i + 1] - ts[i]))

    def breakpoints(self) -> list[float]:
        """Times where dphi/dt jumps: IDA must stop there (tstop) rather than step across."""
        if self.kind == "table":
            return [float(r[0]) for r in self.table]
        if self.kind == "ramp" and self.phi_end is not None:
            return [self.phi_end / self.rate]
        return []

    def initial(self) -> float:
        """phi at t = 0+ (a constant voltage is switched on instantaneously)."""
        return self(0.0)
