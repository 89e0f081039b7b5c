"""Floater tracks as flow readings: the floaters are drifters (pure numpy).

The UAV's radar reads the current one point at a time along a lawnmower survey, so time and
position along the pattern go together: in a current that speeds up, the survey's later points
(further north) read faster water, and the field fit cannot tell a trend from a north-south
gradient until readings repeat. Traced (accelerating, seed 0): the fit took its trend at the 10th
reading, at t = 45 s; until then it said 0.080 m/s at t = 35 s against 0.120 m/s true, with a
stated 1-sigma of 0.005 m/s; 20 s ahead the north-east floater was predicted 1.0 m short
(1-sigma 0.14 m), and it left the area at 56 s, before the 62 s the plan met it at.

Every floater the tracker follows moves with the surface current (plus a small random walk), all
over the area and all the time: a Lagrangian drifter, the oceanographer's oldest current meter.
:class:`DrifterSampler` turns each CONFIRMED track's filtered velocity into one flow reading
(the track's position, its velocity, the velocity's 1-sigma from the track's covariance times
``std_scale``) once per ``period_s`` (every track at the first tracks message of each period, so
the fit is redone once per period, not once per track), while that 1-sigma is at most
``max_velocity_std_mps`` (a track that has gone unseen grows less sure and gives none). The
filter's velocity is an average over its recent detections, so a reading stands for
``dwell_s`` of drift, as a radar reading stands for its dwell.

The readings feed the field fit only (``mode: field``); the uniform mode keeps the paper's
estimate from the radar alone.

Off by default (``drifters.enabled``). With them (and the DWA's freed turn commitment) the traced
run's fit took its trend at t = 35 s instead of 45 s and that run was cleaned, but on the lockstep mission bench (field/improved, the
paper's eight scenarios, seeds 0-4, 39 runs paired with the same runs without them) they cost
missions: 31 against 36 succeeded (5 lost, none gained; in vortex seed 2 a 5 mm contact with a
moving obstacle), accelerating 1 against 3 of 5. With the DWA's freed turn commitment beside them
(dwa.commitment_binds), seeds 0-9: 65 against 67 of 79 paired runs, accelerating 6 against 4,
vortex 7 against 10. The filter's velocities carry the floaters' random walk and the
detections' noise (0.03-0.05 m/s off per axis in the traced run); what that does to the fits of
the other cases was not measured apart from the missions (``bench/prediction.py`` predicts at the
end of the survey, not while the readings come in).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from asv_common.spec import require, spec
from asv_common.status import TrackStatus

from .field import FlowSamples
from .prediction import TrackState


@dataclass(frozen=True)
class DrifterSettings:
    enabled: bool = field(default=False, metadata=spec(
        "use the confirmed floater tracks' velocities as flow readings of the field fit (off: it cost "
        "missions on the bench, see the module docstring)"))
    period_s: float = field(default=5.0, metadata=spec(
        "one reading of every track per period: at the first tracks message at or after each multiple [s]",
        0.1, 1e4))
    max_velocity_std_mps: float = field(default=0.08, metadata=spec(
        "tracks whose velocity 1-sigma (larger axis) exceeds this give no reading [m/s]", 1e-4, 10.0))
    std_scale: float = field(default=1.5, metadata=spec(
        "a reading's 1-sigma is the track's velocity 1-sigma times this (successive readings of one "
        "filter are not independent) [-]", 1.0, 100.0))
    dwell_s: float = field(default=5.0, metadata=spec(
        "the time span a reading stands for (the filter's velocity memory) [s]", 0.0, 600.0))

    def __post_init__(self) -> None:
        for name in ("period_s", "max_velocity_std_mps"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        require(math.isfinite(self.dwell_s) and self.dwell_s >= 0.0, "dwell_s",
                f"must be finite and >= 0, got {self.dwell_s}")
        require(math.isfinite(self.std_scale) and self.std_scale >= 1.0, "std_scale",
                f"must be finite and >= 1, got {self.std_scale}")


class DrifterSampler:
    """Flow readings from the tracks, one of each per period (the module docstring)."""

    def __init__(self, settings: DrifterSettings = DrifterSettings()) -> None:
        self.settings = settings
        self._slot: int | None = None            # the period of the last readings (t // period_s)

    def take(self, tracks: list[TrackState], t_s: float) -> FlowSamples:
        """The readings due at t_s (the tracks' stamp); FlowSamples.empty() when none."""
        s = self.settings
        if not s.enabled or not math.isfinite(t_s):
            return FlowSamples.empty()
        slot = math.floor(t_s / s.period_s + 1e-9)
        if self._slot is not None and slot == self._slot:
            return FlowSamples.empty()
        self._slot = slot                        # (a time going back, a restarted clock, starts again)
        rows = []
        for tr in tracks:
            if tr.status != TrackStatus.CONFIRMED:
                continue
            sd = np.sqrt(np.maximum(np.diag(tr.cov)[2:4], 0.0))
            if float(sd.max()) > s.max_velocity_std_mps:
                continue
            rows.append((tr.xy, tr.velocity, s.std_scale * sd))
        if not rows:
            return FlowSamples.empty()
        n = len(rows)
        return FlowSamples(np.full(n, float(t_s)), np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                           np.array([r[2] for r in rows]), np.full(n, s.dwell_s))
