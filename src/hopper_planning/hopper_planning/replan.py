"""Re-planning from the hops the robot is making (ROS-free): the hops cut from the robot's
samples at its apexes (:class:`HopCollector`), its stiffnesses and dampings identified from
them (:func:`hopper_planning.identification.fit_hops`), and the hop re-optimized for the
identified set (:func:`replan`); the controller then plays it from an apex through its
trajectory load path. CasADi runs here, in the planner's process, never in the loop."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from hopper_description.parameters import HopperParams

from .identification import HopFit, HopRecord, fit_hops


class HopCollector:
    """The robot's samples cut into windows of one domain each: ``on_sample`` per sample (a
    resent sample, the same time again, is kept once), ``on_event`` at each hop event (the
    time of the sample that saw it; ``apex`` counts the hops). A window runs from one event
    to the next, ``margin`` samples clear of each (the estimator sees a domain change a period
    or two late): inside it the flow is one domain's, smooth in the parameters, where a
    window across an impact would make the fit's cost jump with the impact's timing. The
    first ``skip`` hops are left out; a window with a lost sample is dropped (its forces
    would be held in the wrong periods)."""

    def __init__(
        self,
        hops: int = 10,
        skip: int = 2,
        period: float = 1e-3,
        margin: int = 3,
        min_samples: int = 20,
        keep: int = 5000,
    ):
        self.wanted, self.skip, self.period = hops, skip, period
        self.margin, self.min_samples = margin, min_samples
        self._samples: deque = deque(maxlen=keep)
        self._last_event: float | None = None
        self.apexes = 0
        self.windows: list[HopRecord] = []
        self.dropped = 0

    @property
    def hops(self) -> int:
        """Hops whose windows are in (apexes after the skipped ones)."""
        return max(0, self.apexes - self.skip - 1)

    @property
    def done(self) -> bool:
        return self.hops >= self.wanted

    def on_sample(self, t: float, pos, vel, u: float):
        if self._samples and t <= self._samples[-1][0] + 0.25 * self.period:
            return  # a resend (lockstep) or time going back
        self._samples.append((float(t), np.asarray(pos, float), np.asarray(vel, float), u))

    def take(self, samples):
        """The samples of a stretch of the offline loop, as
        :meth:`hopper_planning.closed_loop.NodeLoop.next_apex` lists them
        (``t, pos, vel, u, event kinds``)."""
        for t, pos, vel, u, kinds in samples:
            self.on_sample(t, pos, vel, u)
            for k in kinds:
                self.on_event(k, t)

    def on_event(self, kind: str, t: float):
        start, self._last_event = self._last_event, float(t)
        if kind == "apex":
            self.apexes += 1
        if start is None or self.apexes <= self.skip or self.done:
            return
        m = self.margin * self.period
        rows = [s for s in self._samples if start + m - 1e-9 <= s[0] <= t - m + 1e-9]
        if len(rows) < self.min_samples:
            return
        ts = np.array([r[0] for r in rows])
        if np.abs(np.diff(ts) - self.period).max() > 0.25 * self.period:
            self.dropped += 1
            return
        self.windows.append(
            HopRecord(
                ts,
                np.array([r[1] for r in rows]),
                np.array([r[2] for r in rows]),
                np.array([r[3] for r in rows], float),
            )
        )


def replan(
    nominal: HopperParams,
    hops: list[HopRecord],
    clearance: float,
    out_dir: Path,
    noise=None,
    max_relative_ci: float = 0.1,
):
    """Identify the robot from its hops' windows and, if the fit is identifiable, solve its optimal
    hop at ``clearance`` [m] and write the trajectory file into ``out_dir``. Returns
    ``(fit, path)``; ``path`` is None when the fit was refused (``fit.reason`` says why)."""
    from hopper_control.trajectory_file import save_trajectory
    from hopper_description.model import HopperModel

    from .optimizer import solve_best

    kw = {} if noise is None else {"noise": noise}
    fit = fit_hops(nominal, hops, max_relative_ci=max_relative_ci, **kw)
    if not fit.identifiable:
        return fit, None
    model = HopperModel(fit.params)
    hop = solve_best(model, clearance)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{nominal.model}_{clearance:.2f}_identified_{fit.params.hash}.npz"
    save_trajectory(path, hop, model)
    return fit, path


def fit_summary(fit: HopFit, truth: HopperParams | None = None) -> dict:
    """The identified values with their 95 % half-widths (and, given the truth, the errors)."""
    out = {
        "identifiable": fit.identifiable,
        "reason": fit.reason,
        "hops": fit.hops,
        "rms_whitened": fit.rms_whitened,
        "values": fit.values,
        "ci95": fit.ci95,
    }
    if truth is not None:
        out["relative_error"] = {k: v / getattr(truth, k) - 1.0 for k, v in fit.values.items()}
    return out
