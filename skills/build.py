"""Build phases from keyframes: the shared construction every skill uses.

A skill describes each phase by a few keyframes (tip position, orientation, utensil pitch and
roll); :class:`PhaseBuilder` interpolates them into samples spaced finely enough for robots to
check the path (``spacing_m``) and timed from a speed, so that plans are dense and smooth
without every skill repeating the arithmetic.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .geometry import fork_lowest_offset, quat_angle, slerp, tip_quat
from .plan import Phase

DEFAULT_SPACING_M = 0.004
DEFAULT_ANGLE_SPACING_RAD = 0.05
ROLL_SPACING_RAD = 0.4


@dataclass(frozen=True)
class Key:
    """A keyframe.

    Attributes:
        pos: (3,) tip position in the plate frame, m.
        frame: (4,) utensil frame quaternion: the tip orientation at pitch = roll = 0 for the
            flange pose the skill wants (see :func:`skills.geometry.tip_quat`).
        pitch, roll: utensil joint targets, rad.
    """

    pos: np.ndarray
    frame: np.ndarray
    pitch: float = 0.0
    roll: float = 0.0

    def moved(self, pos=None, frame=None, pitch=None, roll=None) -> Key:
        """A copy with some fields replaced."""
        return Key(np.asarray(self.pos if pos is None else pos, dtype=float),
                   np.asarray(self.frame if frame is None else frame, dtype=float),
                   self.pitch if pitch is None else float(pitch), self.roll if roll is None else float(roll))

    @property
    def quat(self) -> np.ndarray:
        """(4,) tip orientation."""
        return tip_quat(self.frame, self.pitch, self.roll)

    def over_plate(self, x: float, y: float, clearance_m: float) -> Key:
        """This key moved to (x, y) at the height where the fork's lowest point is
        ``clearance_m`` above the plate surface (negative: pressed into it)."""
        return self.moved(pos=[x, y, clearance_m - fork_lowest_offset(self.quat)])


def _cruise(t: np.ndarray, dur: float, ramp: float) -> np.ndarray:
    """Share of a segment covered by time ``t`` (s) of ``dur`` (> 2 ``ramp``): the rate rises as
    a smoothstep over ``ramp`` s, holds, and falls the same way."""
    cruise_len = dur - ramp  # the distance, in units of the cruise rate times 1 s
    x_up = np.clip(t / ramp, 0.0, 1.0)
    x_dn = np.clip((dur - t) / ramp, 0.0, 1.0)
    # distance covered in a ramp whose rate is a smoothstep (3x^2 - 2x^3): ramp (x^3 - x^4 / 2)
    up = ramp * (x_up ** 3 - 0.5 * x_up ** 4)
    dn = ramp * (x_dn ** 3 - 0.5 * x_dn ** 4)
    mid = 0.5 * ramp + np.clip(t, ramp, dur - ramp) - ramp
    pos = np.where(t <= ramp, up, np.where(t >= dur - ramp, cruise_len - dn, mid))
    return pos / cruise_len


class PhaseBuilder:
    """Accumulates phases with continuous time.

    Args:
        spacing_m: largest tip travel between samples, m.
        angle_spacing_rad: largest rotation (tip or utensil joint) between samples, rad.
    """

    def __init__(self, start: Key, t0_s: float = 0.0, spacing_m: float = DEFAULT_SPACING_M,
                 angle_spacing_rad: float = DEFAULT_ANGLE_SPACING_RAD):
        self.key = start
        self.t = t0_s
        self.spacing_m = spacing_m
        self.angle_spacing_rad = angle_spacing_rad
        self.phases: list[Phase] = []
        self._first = True

    def move(self, name: str, keys: list[Key], speed_m_s: float, limit_force_n: float,
             end_force_n: float | None = None, contact: bool = False, angular_speed_rad_s: float = 1.0,
             dwell_s: float = 0.0, plate_press_m: float | None = None,
             cruise_ramp_s: float | None = None) -> PhaseBuilder:
        """Append a phase moving through ``keys`` from the current key.

        The first phase of a plan also holds its start key as its first sample. Each segment's
        duration is the longer of travel / speed and rotation / angular speed.

        Each segment starts and ends at rest. By default it follows a smootherstep, whose peak
        rate is the speed (1.875 times its mean). With ``cruise_ramp_s`` (s) a long segment
        instead ramps up over that time, cruises at the speed and ramps down (its rate a
        smoothstep in each ramp, so acceleration stays continuous): a wrist turning at its cap
        the way FLAIR's saturating controller does, 1.875 times sooner than a smootherstep.
        """
        ts, ps, qs, pitch, roll = [], [], [], [], []
        if self._first:
            ts.append(self.t)
            ps.append(self.key.pos)
            qs.append(self.key.quat)
            pitch.append(self.key.pitch)
            roll.append(self.key.roll)
            self._first = False
        t = self.t
        a = self.key
        for b in keys:
            dist = float(np.linalg.norm(np.asarray(b.pos) - a.pos))
            ang = max(quat_angle(a.frame, b.frame), abs(b.pitch - a.pitch), abs(b.roll - a.roll))
            # The roll axis passes through the tip: rolling moves no arm joint, so it needs
            # only coarse samples; frame and pitch changes swing the arm and need fine ones.
            swing = max(quat_angle(a.frame, b.frame), abs(b.pitch - a.pitch))
            n = max(1, int(np.ceil(dist / self.spacing_m)), int(np.ceil(swing / self.angle_spacing_rad)),
                    int(np.ceil(abs(b.roll - a.roll) / ROLL_SPACING_RAD)))
            cruise = max(dist / speed_m_s, ang / angular_speed_rad_s, 1e-3)  # at the speed throughout
            if cruise_ramp_s is not None and cruise > cruise_ramp_s:
                dur = cruise + cruise_ramp_s
                n = max(n, int(np.ceil(4 * dur / cruise_ramp_s)))  # samples in each ramp
                s = np.arange(1, n + 1) / n
                w = _cruise(dur * s, dur, cruise_ramp_s)
            else:
                # Smootherstep peaks at 1.875x the mean rate: size durations so the peak meets the speed.
                dur = 1.875 * cruise
                s = np.arange(1, n + 1) / n
                # Smootherstep (C2): velocity and acceleration are zero at keyframes and jerk stays
                # finite, so a jerk-limited arm can follow the timed samples closely.
                w = s * s * s * (10 + s * (6 * s - 15)) if n > 2 else s
            ts.extend(t + dur * s)
            ps.extend(a.pos[None] + w[:, None] * (np.asarray(b.pos) - a.pos)[None])
            frames = slerp(a.frame, b.frame, w)
            pw = a.pitch + w * (b.pitch - a.pitch)
            rw = a.roll + w * (b.roll - a.roll)
            qs.extend(tip_quat(f, p, r) for f, p, r in zip(frames, pw, rw, strict=True))
            pitch.extend(pw)
            roll.extend(rw)
            t += dur
            a = b
        if dwell_s > 0:
            ts.append(t + dwell_s)
            ps.append(a.pos)
            qs.append(a.quat)
            pitch.append(a.pitch)
            roll.append(a.roll)
            t += dwell_s
        self.phases.append(Phase(name, np.array(ts), np.array(ps), np.array(qs), np.array(pitch), np.array(roll),
                                 limit_force_n=limit_force_n, end_force_n=end_force_n, contact=contact,
                                 plate_press_m=plate_press_m))
        self.t = t + 0.02  # phases are separated in time: the next starts after this one ends
        self.key = a
        return self

    def path(self, name: str, key_at: Callable[[float], Key], duration_s: float, samples: int,
             limit_force_n: float, contact: bool = False) -> PhaseBuilder:
        """Append a phase following ``key_at(s)`` for s from 0 (the current key) to 1, timed by
        one smootherstep over ``duration_s`` s: a curved motion (an arc, the arm and the wrist
        moving together) that neither stops nor jerks between its samples, as a chain of
        :meth:`move` segments would. ``samples`` points follow the first."""
        if self._first:
            raise ValueError("a plan cannot start with a path phase: move to its start first")
        u = np.arange(1, samples + 1) / samples
        w = u * u * u * (10 + u * (6 * u - 15))
        keys = [key_at(float(x)) for x in w]
        ts = self.t + duration_s * u
        self.phases.append(Phase(name, ts, np.array([k.pos for k in keys]), np.array([k.quat for k in keys]),
                                 np.array([k.pitch for k in keys]), np.array([k.roll for k in keys]),
                                 limit_force_n=limit_force_n, contact=contact))
        self.t = float(ts[-1]) + 0.02
        self.key = keys[-1]
        return self
