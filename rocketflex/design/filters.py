"""The one filter implementation: low-pass, notch and lead/lag sections, in the three forms every controller needs.

A :class:`Filter` gives its transfer-function coefficients (:meth:`Filter.coefficients`, numbers or CasADi
expressions of a scheduled frequency); :func:`section` realises any proper section of order 1 or 2 in
controllable canonical form, and the same realisation serves the ``control.StateSpace`` of the margins and of
the linear closed loop (:meth:`Filter.statespace`) and the CasADi feedback law of ``simulate``
(:class:`rocketflex.design.hold.AttitudeHold`). Transfer functions (w = 2 pi f_hz):

- ``lowpass``: w^2/(s^2 + 2 zeta w s + w^2) (unit DC gain, gain 1/(2 zeta) at w);
- ``notch``: (s^2 + 2 zeta_z w s + w^2)/(s^2 + 2 zeta_p w s + w^2), zeta_p = width, zeta_z = width 10^(-depth/20)
  (``depth`` dB attenuation at f_hz; the -3 dB band is about 2 zeta_p f_hz wide);
- ``lead``: sqrt(a) (s + w/sqrt(a))/(s + w sqrt(a)), a = (1 + sin phi)/(1 - sin phi): phase ``phase_deg`` = phi
  (lead > 0, lag < 0) and unit gain at f_hz (gain 1/sqrt(a) at DC, sqrt(a) at high frequency).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from rocketflex.casadi_tools import time_interpolant
from rocketflex.errors import VehicleError
from rocketflex.interp import interp_rows

FILTER_KINDS = ("lowpass", "notch", "lead")


@dataclass(frozen=True)
class Filter:
    """A filter section: ``kind`` one of lowpass, notch, lead; ``f_hz`` a number or a schedule on ``times``.

    The transfer functions are in the module docstring.

    Parameters
    ----------
    kind : str
        ``"lowpass"``, ``"notch"`` or ``"lead"`` (a lag for a negative ``phase_deg``).
    f_hz : float or tuple of float
        Centre (lowpass: natural) frequency [Hz], or its values at ``times``.
    times : tuple of float, optional
        Schedule times [s] of a tuple ``f_hz`` (interpolated linearly, held beyond).
    zeta : float
        Low-pass damping ratio [-].
    depth : float
        Notch attenuation at ``f_hz`` [dB].
    width : float
        Notch pole damping ratio ``zeta_p`` [-] (the -3 dB band is about ``2 zeta_p f_hz`` wide).
    phase_deg : float
        Lead (> 0) or lag (< 0) phase at ``f_hz`` [deg], in (-80, 80).

    Raises
    ------
    VehicleError
        For an unknown kind, a non-positive frequency, a schedule without matching times, or a phase out of range.
    """

    kind: str
    f_hz: float | tuple = 1.0
    times: tuple | None = None
    zeta: float = 0.7           # lowpass
    depth: float = 20.0         # notch [dB]
    width: float = 0.3          # notch zeta_p
    phase_deg: float = 0.0      # lead (> 0) or lag (< 0) at f_hz

    def __post_init__(self):
        if self.kind not in FILTER_KINDS:
            raise VehicleError("filter kind", self.kind, "one of " + ", ".join(FILTER_KINDS))
        f = np.atleast_1d(np.asarray(self.f_hz, dtype=float))
        if np.any(f <= 0) or not np.all(np.isfinite(f)):
            raise VehicleError("filter f_hz", self.f_hz, "positive frequencies [Hz]")
        if f.size > 1 and (self.times is None or len(self.times) != f.size):
            raise VehicleError("filter times", self.times, f"{f.size} times for the f_hz schedule")
        if not -80.0 < self.phase_deg < 80.0:
            raise VehicleError("filter phase_deg", self.phase_deg, "a phase in (-80, 80) deg")
        object.__setattr__(self, "f_hz", float(f[0]) if f.size == 1 else tuple(float(x) for x in f))
        if self.times is not None:
            object.__setattr__(self, "times", tuple(float(x) for x in self.times))

    def frequency_hz(self, t: float) -> float:
        """The filter frequency at time ``t``.

        Parameters
        ----------
        t : float
            Time of flight [s].

        Returns
        -------
        float
            ``f_hz`` [Hz], interpolated on the schedule (held beyond it).
        """
        if isinstance(self.f_hz, tuple):
            return float(interp_rows(t, self.times, self.f_hz))
        return float(self.f_hz)

    def frequency_expr(self, t):
        """f_hz(t) as a CasADi expression (linear interpolation, held beyond the schedule).

        Parameters
        ----------
        t : casadi.SX
            Time [s].

        Returns
        -------
        float or casadi.SX
            The frequency [Hz] (a float for a constant ``f_hz``).
        """
        if not isinstance(self.f_hz, tuple):
            return self.f_hz
        return time_interpolant(f"f_{self.kind}", np.array(self.times), np.array(self.f_hz))(t)

    def coefficients(self, f_hz):
        """(numerator, monic denominator), highest power first; ``f_hz`` a float or a CasADi expression.

        Parameters
        ----------
        f_hz : float or casadi.SX
            Filter frequency [Hz].

        Returns
        -------
        tuple of list
            ``(num, den)`` of the section in ``s`` [rad/s], ``den`` monic.
        """
        w = 2 * np.pi * f_hz
        if self.kind == "lowpass":
            return [0.0, 0.0, w * w], [1.0, 2 * self.zeta * w, w * w]
        if self.kind == "notch":
            zz = self.width * 10 ** (-self.depth / 20)
            return [1.0, 2 * zz * w, w * w], [1.0, 2 * self.width * w, w * w]
        s = np.sin(np.radians(self.phase_deg))
        ra = np.sqrt((1 + s) / (1 - s))
        return [ra, w], [1.0, w * ra]

    def statespace(self, t: float = 0.0) -> control.StateSpace:
        """The section at time ``t`` as a SISO ``control.StateSpace`` (the realisation of :func:`section`).

        Parameters
        ----------
        t : float
            Time of flight [s] (the frequency of a scheduled filter).

        Returns
        -------
        control.StateSpace
            One input, one output, the order of the section (1 or 2) in states.
        """
        return realise(section(*self.coefficients(self.frequency_hz(t))))


def section(num, den):
    """Controllable canonical realisation (A, B, C, D) as nested lists of a proper SISO section of order 1 or 2
    (``den`` monic, highest power first); entries may be floats or CasADi expressions."""
    n = len(den) - 1
    b = [0.0] * (n + 1 - len(num)) + list(num)
    b0 = b[0]
    if n == 1:
        return [[-den[1]]], [[1.0]], [[b[1] - den[1] * b0]], [[b0]]
    if n == 2:
        return ([[0.0, 1.0], [-den[2], -den[1]]], [[0.0], [1.0]],
                [[b[2] - den[2] * b0, b[1] - den[1] * b0]], [[b0]])
    raise ValueError("sections are of order 1 or 2")


def rolloff(tau):
    """The first-order roll-off 1/(tau s + 1) as (A, B, C, D) nested lists, its state the filtered command
    (``tau x' = u - x``, output x); ``tau`` a float [s]."""
    return [[-1.0 / tau]], [[1.0 / tau]], [[1.0]], [[0.0]]


def realise(sec) -> control.StateSpace:
    """A numeric section (A, B, C, D) as a ``control.StateSpace``."""
    A, B, C, D = (np.array(m, dtype=float) for m in sec)
    return control.ss(A, B, C, D)


def lowpass(f_hz: float, zeta: float = 0.7) -> control.StateSpace:
    """Second-order low-pass w^2/(s^2 + 2 zeta w s + w^2), w = 2 pi f_hz (unit DC gain): ``Filter("lowpass")``."""
    return Filter("lowpass", f_hz, zeta=zeta).statespace()


def notch(f_hz: float, depth: float = 20.0, width: float = 0.3) -> control.StateSpace:
    """Notch (s^2 + 2 zeta_z w s + w^2)/(s^2 + 2 zeta_p w s + w^2): ``depth`` [dB] attenuation at f_hz,
    ``width`` = zeta_p (the -3 dB band is about 2 zeta_p f wide); zeta_z = zeta_p 10^(-depth/20):
    ``Filter("notch")``."""
    return Filter("notch", f_hz, depth=depth, width=width).statespace()
