"""Simulation of the nonlinear faults (hinge friction, pan-head free play) with an ODE integrator.

The motion is piecewise smooth: the frame either slides (Coulomb force ``-F_c sign(v_p)``) or sticks
(``v_p = 0`` while the other forces on it stay within ``F_c``); the pan-head suspension is either in
contact or inside its free play. Each smooth piece is integrated with ``scipy.integrate.solve_ivp``
(DOP853) and ended by a terminal event where the regime changes (velocity through zero, stick force
reaching ``F_c``, the play closing or opening); the integration restarts in the new regime.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

from pantomon_core.errors import PantomonError
from pantomon_core.model.faults import PlantModel
from pantomon_core.rig.plan import TestPlan
from pantomon_core.rig.shaker import Excitation, ShakerCoupling, ShakerMode
from pantomon_core.typing import FloatArray

_MAX_EVENTS = 200_000
_BREAKAWAY_MARGIN = 1e-6
_GRAZING_S = 1e-6


@dataclass(frozen=True)
class _Regime:
    slide: int    # +1 / -1 sliding in that direction, 0 stuck (only with friction)
    contact: int  # +1 / -1 head spring engaged on that side, 0 inside the play (only with play)


class NonlinearSimulator:
    """Integrates a :class:`PlantModel` with friction and/or free play, driven by an excitation.

    Args:
        plant: the plant (nonlinear forces from ``hinge_friction_n`` and ``head_free_play_m``).
        coupling: the shaker's position-mode coupling.
        rtol, atol: integrator tolerances (relative; absolute in SI units of the state).
    """

    def __init__(self, plant: PlantModel, coupling: ShakerCoupling | None = None, rtol: float = 1e-9,
                 atol: float = 1e-12) -> None:
        self.plant = plant
        self.coupling = coupling or ShakerCoupling()
        self.rtol = rtol
        self.atol = atol
        self.event_count = 0
        self.head_gain: float | None = None

    # --- forces --------------------------------------------------------------------------------------
    def _head_spring(self, z: FloatArray, contact: int) -> float:
        """Force of the pan-head suspension on the head (N)."""
        p = self.plant.params
        r = z[1] - z[0]
        if self.plant.head_free_play_m == 0.0:
            return float(-p.k_s * r - p.c_s * (z[3] - z[2]))
        if contact == 0:
            return 0.0
        return float(-p.k_s * (r - contact * self.plant.head_free_play_m) - p.c_s * (z[3] - z[2]))

    def _frame_force_without_friction(self, t: float, z: FloatArray, contact: int,
                                      command: Callable[[float], tuple[int, float, float, float]]) -> float:
        p = self.plant.params
        mode, u, ud, f = command(t)
        force = -p.k_p * z[0] - p.c_p * z[2] - self._head_spring(z, contact)
        if mode == ShakerMode.POSITION:
            c = self.coupling
            force += c.stiffness_n_per_m * (u - z[0]) + c.damping_ns_per_m * (ud - z[2])
        elif mode == ShakerMode.FORCE:
            force += f
        return float(force)

    def _contact_of(self, z: FloatArray) -> int:
        g = self.plant.head_free_play_m
        if g == 0.0:
            return 1
        r = z[1] - z[0]
        return 1 if r > g else (-1 if r < -g else 0)

    def _head_holder(self, t: float, z: FloatArray, command: Callable[[float], tuple[int, float, float, float]]
                     ) -> float:
        """Force of the simulated head holder on the head (N): in position mode, towards ``head_gain * u``."""
        gain = self.head_gain
        if gain is None:
            return 0.0
        mode, u, ud, _ = command(t)
        if mode != ShakerMode.POSITION:
            return 0.0
        c = self.coupling
        return float(c.head_stiffness_n_per_m * (gain * u - z[1]) + c.head_damping_ns_per_m * (gain * ud - z[3]))

    def accelerations(self, t: float, z: FloatArray, regime: _Regime,
                      command: Callable[[float], tuple[int, float, float, float]]) -> tuple[float, float]:
        p = self.plant.params
        head = (self._head_spring(z, regime.contact) + self._head_holder(t, z, command)) / p.m_s
        frame_force = self._frame_force_without_friction(t, z, regime.contact, command)
        friction = self.plant.hinge_friction_n
        if friction > 0.0:
            if regime.slide == 0:
                return 0.0, head
            frame_force -= friction * regime.slide
        return frame_force / p.m_p, head

    # --- integration -----------------------------------------------------------------------------------
    def simulate(self, test: TestPlan | Excitation, t_eval: FloatArray,
                 initial_state: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """States ``(n, 4)`` and accelerations ``(n, 2)`` at the times ``t_eval`` (s, increasing, from 0) of a test
        (a plan, or an excitation without approach), from its initial state unless ``initial_state`` is given."""
        plan = test if isinstance(test, TestPlan) else TestPlan(test, 0.0, 0.0, self.plant.params, self.coupling)

        def command(t: float) -> tuple[int, float, float, float]:
            c = plan.commands(np.array([t]))
            return int(c.mode[0]), float(c.position_m[0]), float(c.velocity_mps[0]), float(c.force_n[0])

        z = plan.initial_state() if initial_state is None else np.asarray(initial_state, float)
        self.head_gain = plan.head_gain
        t_end = float(t_eval[-1])
        breaks = sorted({0.0, *[b for b in _profile_breaks(plan) if 0.0 < b < t_end], t_end})
        states = np.empty((t_eval.shape[0], 4))
        accels = np.empty((t_eval.shape[0], 2))
        filled = np.zeros(t_eval.shape[0], bool)
        for seg_start, seg_end in itertools.pairwise(breaks):
            last = float(np.nextafter(seg_end, -np.inf))

            def segment_command(t: float, first: float = seg_start, last: float = last
                                ) -> tuple[int, float, float, float]:
                # the profile jumps at segment ends: keep each segment on its own side of the jump
                return command(min(max(t, first), last))

            z = self._integrate_segment(seg_start, seg_end, z, t_eval, states, accels, filled,
                                        segment_command)
        if not filled.all():
            raise PantomonError("nonlinear simulation left samples without a state (integrator failure)")
        return states, accels

    def _initial_regime(self, t: float, z: FloatArray,
                        command: Callable[[float], tuple[int, float, float, float]],
                        fired: set[str], previous: _Regime | None) -> _Regime:
        """The regime to integrate next. ``fired`` names the events that ended the previous piece: on the
        switching surface itself the state alone is ambiguous, so the event decides."""
        if "closes" in fired:
            contact = 1 if z[1] - z[0] > 0 else -1
        elif "opens" in fired:
            contact = 0
        elif previous is not None:
            contact = previous.contact
        else:
            contact = self._contact_of(z)
        friction = self.plant.hinge_friction_n
        if friction == 0.0:
            return _Regime(1, contact)
        f = self._frame_force_without_friction(t, z, contact, command)
        if "grazing" in fired:
            return _Regime(0, contact)
        if "breakaway" in fired:
            return _Regime(1 if f > 0 else -1, contact)
        if previous is not None and "velocity_zero" not in fired:
            return _Regime(previous.slide, contact)
        if "velocity_zero" not in fired and abs(z[2]) > 1e-12:
            return _Regime(1 if z[2] > 0 else -1, contact)
        if abs(f) <= friction * (1.0 + _BREAKAWAY_MARGIN):
            return _Regime(0, contact)
        return _Regime(1 if f > 0 else -1, contact)

    def _integrate_segment(self, t0: float, t1: float, z: FloatArray, t_eval: FloatArray, states: FloatArray,
                           accels: FloatArray, filled: npt.NDArray[np.bool_],
                           command: Callable[[float], tuple[int, float, float, float]]) -> FloatArray:
        t = t0
        z = np.array(z, float)
        fired: set[str] = set()
        regime: _Regime | None = None
        while t < t1:
            regime = self._initial_regime(t, z, command, fired, regime)
            if regime.slide == 0 and self.plant.hinge_friction_n > 0:
                z[2] = 0.0

            def rhs(tt: float, zz: FloatArray, regime: _Regime = regime) -> FloatArray:
                ap, as_ = self.accelerations(tt, zz, regime, command)
                vp = 0.0 if regime.slide == 0 and self.plant.hinge_friction_n > 0 else zz[2]
                return np.array([vp, zz[3], ap, as_])

            events = self._events(regime, command)
            sol = solve_ivp(rhs, (t, t1), z, method="DOP853", rtol=self.rtol, atol=self.atol,
                            events=[e for _, e in events] or None, dense_output=True)
            if sol.status == -1:
                raise PantomonError(f"nonlinear simulation failed at t = {t:.6g} s: {sol.message}")
            t_stop = float(sol.t[-1])
            # a sample at a switching instant belongs to the piece that starts there (the commands and
            # regime from that instant on, as in the linear plant); the last sample to the last piece
            before = t_eval <= t_stop if t_stop >= t_eval[-1] else t_eval < t_stop
            inside = (t_eval >= t) & before & ~filled
            if inside.any():
                ts = t_eval[inside]
                zs = sol.sol(ts).T
                states[inside] = zs
                accels[inside] = [self.accelerations(float(a), b, regime, command)
                                  for a, b in zip(ts, zs, strict=True)]
                filled |= inside
            z = sol.y[:, -1].copy()
            fired = set()
            if sol.status == 1:
                self.event_count += 1
                if self.event_count > _MAX_EVENTS:
                    raise PantomonError("nonlinear simulation: too many regime changes (chattering)")
                fired = {name for (name, _), te in zip(events, sol.t_events, strict=True) if te.size}
                if "velocity_zero" in fired:
                    z[2] = 0.0
                    if t_stop - t < _GRAZING_S:
                        # a slip that ends as soon as it starts: the force only grazed F_c; stick
                        fired.add("grazing")
            t = t_stop
        return z

    def _events(self, regime: _Regime, command: Callable[[float], tuple[int, float, float, float]]
                ) -> list[tuple[str, Callable[[float, FloatArray], float]]]:
        events: list[tuple[str, Callable[[float, FloatArray], float]]] = []
        friction = self.plant.hinge_friction_n
        if friction > 0:
            if regime.slide != 0:
                def velocity_zero(t: float, z: FloatArray) -> float:
                    return float(z[2])
                velocity_zero.terminal = True  # type: ignore[attr-defined]
                velocity_zero.direction = -regime.slide  # type: ignore[attr-defined]
                events.append(("velocity_zero", velocity_zero))
            else:
                def breakaway(t: float, z: FloatArray) -> float:
                    # the margin keeps a force that only grazes F_c from toggling stick/slip endlessly
                    return (abs(self._frame_force_without_friction(t, z, regime.contact, command))
                            - friction * (1.0 + _BREAKAWAY_MARGIN))
                breakaway.terminal = True  # type: ignore[attr-defined]
                breakaway.direction = 1  # type: ignore[attr-defined]
                events.append(("breakaway", breakaway))
        g = self.plant.head_free_play_m
        if g > 0:
            if regime.contact == 0:
                # one event per side: the play opens on one side, where ``|r| - g`` starts at zero, so a
                # single ``|r| - g`` event misses the closing on the other side when one integrator step
                # crosses the whole gap
                def closes_up(t: float, z: FloatArray) -> float:
                    return float(z[1] - z[0] - g)

                def closes_down(t: float, z: FloatArray) -> float:
                    return float(z[1] - z[0] + g)
                closes_up.terminal = True  # type: ignore[attr-defined]
                closes_up.direction = 1  # type: ignore[attr-defined]
                closes_down.terminal = True  # type: ignore[attr-defined]
                closes_down.direction = -1  # type: ignore[attr-defined]
                events.append(("closes", closes_up))
                events.append(("closes", closes_down))
            else:
                side = regime.contact

                def opens(t: float, z: FloatArray) -> float:
                    return float(side * (z[1] - z[0]) - g)
                opens.terminal = True  # type: ignore[attr-defined]
                opens.direction = -1  # type: ignore[attr-defined]
                events.append(("opens", opens))
        return events


def _profile_breaks(plan: TestPlan) -> list[float]:
    """Instants where the plan's commands jump (the integrator must restart there)."""
    out = [plan.approach_s, plan.engaged_until_s]
    at = getattr(plan.excitation, "at_s", None)
    if at is not None:
        out.append(plan.approach_s + float(at))
    return out
