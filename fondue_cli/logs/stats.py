"""Figures the writer keeps while a run is logged, written at close as ``fondue.summary``.

``fondue log inspect`` reads them from that one metadata record instead of scanning the data.
Error figures are over every logged sample (the run report, ``fondue.report``, holds the
figures of docs/run-report.md, measured over the tracked motion only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fondue_cli.robot import panda


def _f(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def figures(values: np.ndarray) -> dict[str, float | None]:
    """median, p95, max, final of a 1-D array (None when empty)."""
    if values.size == 0:
        return {"median": None, "p95": None, "max": None, "final": None}
    return {"median": _f(np.median(values)), "p95": _f(np.percentile(values, 95)),
            "max": _f(values.max()), "final": _f(values[-1])}


@dataclass
class ArmStats:
    position_error: list[np.ndarray] = field(default_factory=list)  # m
    orientation_error: list[np.ndarray] = field(default_factory=list)  # rad
    peak_torque_fraction: float = 0.0  # max |tau| / tau_max over joints and samples
    peak_joint_velocity_fraction: float = 0.0  # max |dq| / dq_max

    def add(self, pe: np.ndarray, oe: np.ndarray, tau: np.ndarray, dq: np.ndarray) -> None:
        self.position_error.append(np.array(pe, dtype=float))
        self.orientation_error.append(np.array(oe, dtype=float))
        if len(tau):
            self.peak_torque_fraction = max(self.peak_torque_fraction,
                                            float(np.max(np.abs(tau) / panda.TAU_MAX)))
            self.peak_joint_velocity_fraction = max(self.peak_joint_velocity_fraction,
                                                    float(np.max(np.abs(dq) / panda.DQ_MAX)))

    def as_dict(self) -> dict:
        pe = np.concatenate(self.position_error) if self.position_error else np.zeros(0)
        oe = np.concatenate(self.orientation_error) if self.orientation_error else np.zeros(0)
        return {"position_error_m": figures(pe), "orientation_error_rad": figures(oe),
                "peak_torque_fraction": self.peak_torque_fraction,
                "peak_joint_velocity_fraction": self.peak_joint_velocity_fraction}


@dataclass
class Step:
    name: str
    t_start: float
    t_end: float | None = None
    ok: bool | None = None  # None while running
    reason: str | None = None

    def as_dict(self) -> dict:
        duration = None if self.t_end is None else self.t_end - self.t_start
        return {"name": self.name, "ok": self.ok, "t_start_s": self.t_start,
                "duration_s": duration, "reason": self.reason}


@dataclass
class RunStats:
    """Everything ``fondue.summary`` holds, accumulated chunk by chunk."""

    arms: dict[str, ArmStats] = field(default_factory=dict)
    samples: int = 0
    t_first: float | None = None
    t_last: float | None = None
    steps: list[Step] = field(default_factory=list)
    errors: list[dict] = field(default_factory=list)  # {t_s, message}
    warnings: int = 0
    temperatures: dict[str, dict] = field(default_factory=dict)  # sensor -> {min, max, last}

    def add_time(self, t: np.ndarray) -> None:
        if len(t):
            self.samples += len(t)
            self.t_first = float(t[0]) if self.t_first is None else self.t_first
            self.t_last = float(t[-1])

    def add_temperature(self, sensor: str, celsius: np.ndarray) -> None:
        if len(celsius) == 0:
            return
        d = self.temperatures.setdefault(sensor, {"min_c": math.inf, "max_c": -math.inf, "last_c": None})
        d["min_c"] = min(d["min_c"], float(np.min(celsius)))
        d["max_c"] = max(d["max_c"], float(np.max(celsius)))
        d["last_c"] = float(celsius[-1])

    def step_started(self, name: str, t: float) -> None:
        self.steps.append(Step(name, t))

    def step_finished(self, name: str, t: float, ok: bool, reason: str | None) -> None:
        for s in reversed(self.steps):
            if s.name == name and s.ok is None:
                s.t_end, s.ok, s.reason = t, ok, reason
                return
        self.steps.append(Step(name, t, t, ok, reason))

    def as_dict(self, ended: str) -> dict:
        duration = 0.0 if self.t_first is None or self.t_last is None else self.t_last - self.t_first
        return {
            "ended": ended,  # "closed" | "aborted: ..." (the writer saw its run die)
            "samples": self.samples,
            "t_first_s": self.t_first,
            "t_last_s": self.t_last,
            "duration_s": duration,
            "arms": {name: a.as_dict() for name, a in self.arms.items()},
            "steps": [s.as_dict() for s in self.steps],
            "errors": self.errors,
            "warnings": self.warnings,
            "temperatures": self.temperatures,
        }
