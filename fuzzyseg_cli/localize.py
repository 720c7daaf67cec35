"""The localization loop (docs/method.md §5): readings → local map → fuzzy grid → estimates.

A :class:`Localizer` is built from a map and the parameters; :meth:`Localizer.step` takes
one cycle's :class:`Readings` and returns its :class:`~fuzzyseg_cli.grid.estimate.Estimate`.
One cycle per laser scan (at ``grid.cycle_rate`` when the log has no scans):

1. sonar readings up to the cycle's stamp go into the
   :class:`~fuzzyseg_cli.segments.sonar.SonarRing`;
2. once the robot has moved ``update_min_d`` or turned ``update_min_a_deg`` since the last
   update (and at the first cycle): laser segments of the scan (``base_link``, placed in
   ``odom``) and the ring's new sonar segments are inserted into the
   :class:`~fuzzyseg_cli.fusion.LocalMap`; the grid is predicted by the odometry increment
   since the last update and every local-map segment with new evidence is applied
   (product update), strongest first;
3. the estimate of the grid, composed with the odometry increment not yet applied.

Between updates the grid does not change; the reported pose is the last estimate moved by
the pending odometry increment, and its box is moved and grown by it.

:func:`readings` turns a :class:`~fuzzyseg_cli.records.Log` into the cycles' readings;
:meth:`Localizer.run` steps through a whole log with a :class:`RunRecorder` (timing, belief
snapshots, the run record); :func:`localize` is both in one call.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from . import fusion
from .budget import check_grid
from .config import Config
from .errors import FuzzysegError
from .geometry import compose, relative, wrap_angle
from .grid.belief import PossibilityGrid, active_window
from .grid.estimate import Estimate, estimate
from .grid.observe import ObservedRows, Observer
from .grid.predict import predict
from .grid.refine import match_segments, refine_pose
from .grid.update import APPLIED, OFF_TRACK, OUTLIER, moved_enough, observe_gated
from .linemap import LineMap
from .records import (
    BeliefSnapshot,
    Estimates,
    FuzzySegments,
    LaserScans,
    LocalizationRun,
    Log,
    RunInfo,
    Sensor,
    SonarReadings,
    sensor_names,
)
from .segments import (
    SonarBatch,
    SonarFeed,
    interpolate_odometry,
    median_scan_step,
    scan_segments,
    sonar_ring,
)
from .segments.fit import transform_segments
from .snapshots import SnapshotLog


def clip_to_range(segs: FuzzySegments, radius: float) -> FuzzySegments:
    """Segments (``base_link``) cut to the part within ``radius`` [m] of the robot.

    A local-map segment fused along a long wall carries the odometric drift of that walk
    at its far end; only the part near the robot places its extent well. The line (ρ, θ,
    tρ, tθ) is kept; segments wholly beyond ``radius`` are dropped.
    """
    if radius <= 0 or len(segs) == 0:
        return segs
    s, e = segs.start, segs.end
    d = e - s
    a = (d * d).sum(axis=1)
    b = 2.0 * (s * d).sum(axis=1)
    c = (s * s).sum(axis=1) - radius * radius
    disc = b * b - 4.0 * a * c
    ok = (disc >= 0.0) & (a > 0.0)
    root = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = np.clip((-b - root) / (2.0 * a), 0.0, 1.0)
        t1 = np.clip((-b + root) / (2.0 * a), 0.0, 1.0)
    ok &= t1 > t0
    out = segs.select(ok)
    out.start = s[ok] + t0[ok, None] * d[ok]
    out.end = s[ok] + t1[ok, None] * d[ok]
    return out


PENDING_LENGTH_ERROR = 0.05  # -, odometric length error per metre not yet in the grid
REST_SHARE = 0.05  # -, a robot whose odometry moved less than this share of update_min_d
#   and update_min_a_deg since the previous cycle is at rest (nomotion update once tracking)


def moved_estimate(est: Estimate, pending: np.ndarray) -> Estimate:
    """``est`` moved by the robot-frame increment ``pending`` not yet in the grid; the box
    moves with it and grows with the distance."""
    dist = math.hypot(pending[0], pending[1])
    if dist == 0.0 and pending[2] == 0.0:
        return est
    moved = compose(est.pose, pending)
    shift = moved[:2] - est.pose[:2]
    bx, by, bt = est.box_x, est.box_y, est.box_theta
    half = 0.5 * (bt[1] - bt[0])
    # the heading interval swings the moved pose sideways; the length error is a share of
    # the distance
    grow = dist * math.sin(min(half, math.pi / 2)) + dist * PENDING_LENGTH_ERROR
    bx = np.array([bx[0] + shift[0] - grow, bx[1] + shift[0] + grow])
    by = np.array([by[0] + shift[1] - grow, by[1] + shift[1] + grow])
    if bt[1] - bt[0] < 2 * math.pi - 1e-9:
        lo = float(wrap_angle(bt[0] + pending[2]))
        bt = np.array([lo, lo + (bt[1] - bt[0])])
    return Estimate(moved, est.reliability, est.converged, bx, by, bt)


@dataclass
class Readings:
    """What the robot sensed in one cycle.

    ``stamp_ns`` [ns]; ``odom`` (3,) the odometric pose (x, y, yaw) in ``odom`` at the stamp;
    ``odometer`` [m] the odometric distance travelled so far; ``scan`` (B,) [m] the ranges
    of this cycle's laser scan, or ``None``; ``sonar`` the sonar readings since the previous
    cycle, or ``None``.
    """

    stamp_ns: int
    odom: np.ndarray
    odometer: float
    scan: np.ndarray | None = None
    sonar: SonarBatch | None = None


def readings(log: Log, use_laser: bool, use_sonar: bool, cycle_rate: float
             ) -> tuple[int, Iterator[Readings]]:
    """``(number of cycles, the cycles' readings)`` of ``log``: one cycle per laser scan
    and cycles without a scan through gaps (:func:`gap_cycles`), or every
    ``1 / cycle_rate`` s [Hz] over the log when it has no scans."""
    if log.scans is not None and len(log.scans):
        stamps, scan_of = gap_cycles(np.asarray(log.scans.stamps_ns, dtype=np.int64))
    else:
        step = int(round(1e9 / cycle_rate))
        stamps = np.arange(log.start_ns, log.end_ns + 1, step, dtype=np.int64)
        scan_of = np.full(len(stamps), -1)
    odom, odometer = interpolate_odometry(log.odom, stamps)
    feed = SonarFeed(log) if use_sonar else None

    def cycles() -> Iterator[Readings]:
        for i, t in enumerate(stamps):
            k = scan_of[i]
            yield Readings(int(t), odom[i], float(odometer[i]),
                           log.scans.ranges[k] if use_laser and k >= 0 else None,
                           feed.until(int(t)) if feed is not None else None)

    return len(stamps), cycles()


GAP_FACTOR = 1.5  # -, a pause between scans longer than this many scan periods is a gap
UNSEEN_SCANS = 3  # -, unseen also needs this many median scan periods (or scans' travel)
UNSEEN_STEP_PERCENTILE = 90  # %, the scans' travel counted in steps of this percentile


def gap_cycles(scan_stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cycle stamps [ns] and, per cycle, the index of its scan (-1: none).

    One cycle per scan; inside a gap between scans (longer than ``GAP_FACTOR`` median scan
    periods: a laser dropout) the cycles go on at the scan period without a scan, so that
    estimates keep coming from odometry (docs/formats.md "Localization results").
    """
    n = len(scan_stamps)
    if n < 3:
        return scan_stamps, np.arange(n)
    dt = np.diff(scan_stamps)
    period = int(np.median(dt))
    if period <= 0:
        return scan_stamps, np.arange(n)
    stamps, index = [scan_stamps[:1]], [np.zeros(1, np.int64)]
    for k in np.flatnonzero(dt > GAP_FACTOR * period):
        fill = np.arange(scan_stamps[k] + period, scan_stamps[k + 1] - period // 2, period)
        stamps.append(fill)
        index.append(np.full(len(fill), -1, np.int64))
    stamps.append(scan_stamps[1:])
    index.append(np.arange(1, n))
    all_stamps, all_index = np.concatenate(stamps), np.concatenate(index)
    order = np.argsort(all_stamps, kind="stable")
    return all_stamps[order], all_index[order]


_APPLIED, _OUTLIER, _OFF_TRACK = APPLIED, OUTLIER, OFF_TRACK  # an offered observation's fate


class Localizer:
    """Global localization on the fuzzy possibility grid of ``line_map`` (frame ``map``),
    from total ignorance.

    ``laser`` and ``sonar`` describe the sensors whose readings :meth:`step` will get
    (beam geometry and mount; transducer mounts and limits); ``None`` for a sensor not used.
    """

    def __init__(self, line_map: LineMap, config: Config, laser: LaserScans | None = None,
                 sonar: SonarReadings | None = None,
                 initial_pose: tuple[float, ...] | None = None) -> None:
        if laser is None and sonar is None:
            raise FuzzysegError("a localizer needs a laser or a sonar ring")
        self.started = (time.perf_counter(), time.process_time())  # wall, CPU [s]
        self.config = config
        self.line_map = line_map
        self.laser = laser
        gcfg = config.grid
        check_grid(line_map, gcfg)  # refuse, before allocating, a grid beyond the budget
        if initial_pose is None:
            self.grid = PossibilityGrid.ignorance(line_map, gcfg)
        else:  # (x, y, θ, σ_xy, σ_θ): a known start instead of total ignorance
            self.grid = PossibilityGrid.around(line_map, gcfg, initial_pose[:3],
                                               *initial_pose[3:5])
        # a wall split into many pieces is indexed as one (the index costs per segment)
        self.observer = Observer(self.grid, line_map.merged(), gcfg,
                                 laser_range=laser.range_max if laser is not None else None,
                                 sonar_range=sonar.max_range if sonar is not None else None)
        # the band index of each sensor given (built, or read from the cache) is set-up
        # per map, like the grid: not a cost of the first cycle that needs it
        for kind, given in (("laser", laser), ("sonar", sonar)):
            if given is not None:
                self.observer.band(kind)
        self.local_map = fusion.LocalMap(config.fusion)
        self.ring = sonar_ring(sonar, config.sonar) if sonar is not None else None
        self.updates = 0  # grid updates so far
        self.outliers = 0  # observations the outlier gate rejected
        self._recent: deque[bool] = deque(maxlen=gcfg.lost_window)  # rejected, of the last few
        self._ref: np.ndarray | None = None  # odometric pose at the last grid update
        self._estimate: Estimate | None = None  # the estimate at the last grid update
        self._tracking = False  # a converged estimate has been reported
        self._seen: tuple[int, float] | None = None  # (stamp ns, odometer m) at the last
        #   update that applied an observation: the robot is "unseen" when either is far
        self._reacquire = 0  # updates with applied observations still owed after a gap
        self._last_good: Estimate | None = None  # the last finite estimate
        self._last_scan_ns: int | None = None  # stamp of the last cycle with a scan
        self._applied = 0  # observations the last update applied
        self._guarded = 0  # updates so far at the last _guard (did this cycle update?)
        self._update_ns: int | None = None  # stamp of the last grid update
        self._prev_odom: np.ndarray | None = None  # the previous cycle's odometric pose
        self._still = True  # every cycle since the first update was at rest
        self._fix_since: tuple[int, np.ndarray] | None = None  # (stamp ns, pose) of the first
        #   of the consecutive converged updates of one hypothesis while still (standing fix)
        # (ns, m) without an applied observation after which the robot is unseen; run()
        # raises them for logs with sparse scans (corrected CARMEN logs: one per ~3 s, ~1 m)
        self.unseen_limits = (gcfg.unseen_time * 1e9, gcfg.unseen_travel)

    def step(self, r: Readings) -> Estimate:
        """Take one cycle's readings; the estimate of the robot's pose in ``map`` now."""
        gcfg = self.config.grid
        if self.ring is not None and r.sonar is not None:
            r.sonar.into(self.ring)
        self._after_gap(r)
        pending = np.zeros(3) if self._ref is None else relative(self._ref, r.odom)
        nomotion = self._nomotion_due(r)  # (called every cycle: it keeps the previous odometry)
        if self._ref is None or moved_enough(pending, gcfg) or nomotion:
            # Like AMCL, readings are processed only once the robot has moved or turned
            # enough: a standing robot adds no independent evidence, and skipping the scans
            # in between halves the work at walking speed.
            self._insert_segments(r)
            if self._ref is not None:
                predict(self.grid, pending, gcfg, self._window())
            obs = self._apply_observations(r.odom)
            applied = self._applied  # observations applied this update
            # once a fix has been reported, the previous estimate moved by the odometry
            # breaks the ties of a plateau and is kept while its hypothesis stands
            # (grid/estimate.py, "Tracking"), unless observations stopped fitting (lost)
            lost = sum(self._recent) > gcfg.lost_share * max(len(self._recent), 1)
            prior = compose(self._estimate.pose, pending) if self._tracking and not lost \
                else None
            self._ref = r.odom.copy()
            pending = np.zeros(3)
            est = estimate(self.grid, gcfg, prior)
            self.updates += 1
            self._update_ns = r.stamp_ns
            # one view of a building is not a fix yet, unless a robot standing still since
            # its first update has held one fix for standing_span
            if (not self._tracking and self.updates < gcfg.min_updates
                    and not self._standing_fix(r.stamp_ns, est)):
                est = Estimate(est.pose, est.reliability, False, est.box_x, est.box_y,
                               est.box_theta)
            # observations that stopped fitting: not converged, whatever the blob looks like
            if est.converged and lost:
                est = Estimate(est.pose, est.reliability, False, est.box_x, est.box_y,
                               est.box_theta)
            if est.converged and gcfg.refine:  # sub-cell refinement (grid/refine.py)
                est = Estimate(refine_pose(est.pose, obs, self.line_map, gcfg), est.reliability,
                               True, est.box_x, est.box_y, est.box_theta)
            self._tracking = self._tracking or est.converged
            self._estimate = est
            self._note_seen(r, applied)
        elif r.scan is not None and not self._unseen(r):
            self._seen = (r.stamp_ns, self._seen[1])  # standing still in view: still seen
        return self._guard(r, moved_estimate(self._estimate, pending))

    def _nomotion_due(self, r: Readings) -> bool:
        """An update without enough motion, only at rest (the odometry moved less than
        ``REST_SHARE`` of the update thresholds since the previous cycle; docs/method.md §5.7):
        until the first fix, a standing robot's scan every ``nomotion_period`` [s] (AMCL's
        nomotion update); once tracking, one scan when the robot has come to rest short of
        ``update_min_d`` / ``update_min_a_deg`` since the last update (that update's scan was
        taken on the move, and the pose would otherwise stay as it left it)."""
        gcfg = self.config.grid
        prev, self._prev_odom = self._prev_odom, r.odom.copy()
        at_rest = prev is None or self._at_rest(relative(prev, r.odom))
        self._still = self._still and at_rest
        if (gcfg.nomotion_period <= 0.0 or r.scan is None or self._update_ns is None
                or prev is None or self._ref is None or not at_rest):
            return False
        if not self._tracking:
            return r.stamp_ns - self._update_ns >= gcfg.nomotion_period * 1e9
        return not self._at_rest(relative(self._ref, r.odom))

    def _at_rest(self, step: np.ndarray) -> bool:
        """Is the robot-frame odometry ``step`` (dx, dy [m], dθ [rad]) within ``REST_SHARE`` of
        ``update_min_d`` and ``update_min_a_deg``?"""
        gcfg = self.config.grid
        return bool(math.hypot(step[0], step[1]) < REST_SHARE * gcfg.update_min_d
                    and abs(step[2]) < REST_SHARE * math.radians(gcfg.update_min_a_deg))

    def _standing_fix(self, stamp_ns: int, est: Estimate) -> bool:
        """Before ``min_updates`` (docs/method.md §5.7 "Standing fix"): has a robot at rest
        in every cycle since its first update held one fix for ``standing_span`` [s], i.e.
        has every update since ``stamp_ns − standing_span`` given a converged ``est`` within
        ``track_radius`` and ``track_angle_deg`` of the first of them? Its repeated views are
        not new evidence about the place (§5.5), so their number does not count; that one
        hypothesis keeps beating every other one while the robot stands does."""
        gcfg = self.config.grid
        if gcfg.standing_span <= 0.0 or not self._still or not est.converged:
            self._fix_since = None
            return False
        if self._fix_since is not None:
            first = self._fix_since[1]
            if (math.hypot(*(est.pose[:2] - first[:2])) > gcfg.track_radius
                    or abs(wrap_angle(est.pose[2] - first[2]))
                    > math.radians(gcfg.track_angle_deg)):
                self._fix_since = None  # another hypothesis: its span starts now
        if self._fix_since is None:
            self._fix_since = (stamp_ns, est.pose.copy())
        return stamp_ns - self._fix_since[0] >= gcfg.standing_span * 1e9

    # --- faults in the data (docs/formats.md "Localization results"): gaps, NaN guards
    def _after_gap(self, r: Readings) -> None:
        """The first scan after a laser gap longer than ``unseen_time``: the local map is
        started afresh (its segments were placed by odometry that may not hold: kidnap)."""
        if r.scan is None:
            return
        last, self._last_scan_ns = self._last_scan_ns, r.stamp_ns
        if last is not None and r.stamp_ns - last > self.unseen_limits[0]:
            self.local_map = fusion.LocalMap(self.config.fusion)

    def _note_seen(self, r: Readings, applied: int) -> None:
        """After an update: remember when an observation was last applied."""
        if applied == 0:
            return
        if self._seen is None or self._unseen(r):
            self._reacquire = self.config.grid.reacquire_updates if self._seen else 0
        elif self._reacquire > 0:
            self._reacquire -= 1
        self._seen = (r.stamp_ns, r.odometer)

    def _unseen(self, r: Readings) -> bool:
        time_ns, travel = self.unseen_limits
        return self._seen is None or (r.stamp_ns - self._seen[0] > time_ns
                                      or r.odometer - self._seen[1] > travel)

    def _guard(self, r: Readings, est: Estimate) -> Estimate:
        """Never a NaN pose; not converged while the robot is unseen or being reacquired."""
        if not (np.isfinite(est.pose).all() and np.isfinite(est.box_x).all()
                and np.isfinite(est.box_y).all()):
            if self._last_good is None:
                raise FuzzysegError("the localization produced no finite estimate")
            est = self._last_good
        gcfg = self.config.grid
        rejected = sum(self._recent) / max(len(self._recent), 1)
        in_gap = self.laser is not None and r.scan is None  # a cycle without its scan
        converged = (est.converged and not in_gap and not self._unseen(r)
                     and self._reacquire == 0 and rejected <= gcfg.converged_max_outliers)
        updated, self._guarded = self.updates != self._guarded, self.updates
        if (converged and not updated and gcfg.standing_fit > 0.0 and r.scan is not None
                and self.laser is not None and self._ref is not None
                and np.array_equal(r.odom, self._ref)):
            converged = self._standing_fits(r, est.pose)
        if converged != est.converged:
            est = Estimate(est.pose, est.reliability, converged, est.box_x, est.box_y,
                           est.box_theta)
        self._last_good = est
        return est

    def _standing_fits(self, r: Readings, pose: np.ndarray) -> bool:
        """A scan taken while the odometry has not moved at all since the last update (no
        update processes it): do segments holding ``standing_fit`` of its readings match a
        map segment at ``pose`` (:func:`~fuzzyseg_cli.grid.refine.match_segments`)? The
        odometry may have frozen while the robot turned (Seattle, scan 26 -> 27: 80.6 deg)."""
        segs = scan_segments(r.scan, self.laser, self.config.laser, r.stamp_ns)
        if len(segs) == 0:
            return True
        k = np.asarray(segs.k, float)
        matched = match_segments(pose, segs, self.line_map)[0] >= 0
        return bool(k[matched].sum() >= self.config.grid.standing_fit * k.sum())

    def _window(self) -> tuple[int, int, int, int]:
        gcfg = self.config.grid
        return active_window(self.grid, gcfg.window_threshold, gcfg.window_margin)

    def _insert_segments(self, r: Readings) -> None:
        """This cycle's laser segments and the ring's new sonar segments into the local map."""
        parts: list[FuzzySegments] = []
        if self.laser is not None and r.scan is not None:
            parts.append(transform_segments(
                scan_segments(r.scan, self.laser, self.config.laser, r.stamp_ns), r.odom))
        if self.ring is not None:
            parts.append(self.ring.extract(r.odometer))
        self.local_map.insert(FuzzySegments.concat(parts), r.odometer)

    def _apply_observations(self, odom_pose: np.ndarray) -> FuzzySegments:
        """Every local-map segment with new evidence, seen from ``odom_pose``, applied to
        the grid (the product update), strongest first; returns them (``base_link``).

        While tracking (a fix reported, observations still fitting), each observation is
        also gated against the tracked pose (``track_gate``), and when most of an update's
        observations are rejected the step's odometry is taken as wrong: every heading set
        is widened by ``recover_heading_deg`` and the rejected ones are offered again
        (``recover_share``; docs/method.md §5.7)."""
        gcfg = self.config.grid
        obs = self.local_map.observations(odom_pose)
        # short sonar segments are mostly echoes off corners and door edges
        obs = obs.select((obs.source != Sensor.SONAR) | (obs.lengths >= gcfg.sonar_min_length))
        obs = clip_to_range(obs, gcfg.observation_range)
        if gcfg.strongest_first:
            obs = obs.select(np.argsort(-obs.k, kind="stable"))
        prior = self._track_prior(odom_pose)
        rows = self.observer.prepare(obs)  # the sensor model's terms, once per cycle
        rejected, off_track = [], []
        share = None  # the tracked hypothesis' share of the peak, once known
        for j in range(len(obs)):
            result, share = self._offer(rows, j, prior, gcfg.track_angle_deg, share=share)
            applied = result == _APPLIED
            self.outliers += not applied
            self._recent.append(not applied)
            if not applied:
                rejected.append(j)
            if result == _OFF_TRACK:
                off_track.append(j)
        n_applied = len(obs) - len(rejected)
        k = np.asarray(obs.k, float)
        # (almost) none of the evidence fits where the odometry put the robot
        if (prior is not None and len(rejected) >= gcfg.recover_min
                and k[rejected].sum() > gcfg.recover_share * k.sum()):
            # the odometry of this step is suspect (it froze through a turn): widen every
            # heading set by recover_heading_deg and every position by the step's length (the
            # step taken with a heading that far off lands up to that far away), and offer
            # the rejected observations again, gated on the widened tracked pose
            step = float(np.hypot(*relative(self._ref, odom_pose)[:2]))
            predict(self.grid, np.zeros(3), dataclasses.replace(
                gcfg, blur_min=step, heading_blur_min_deg=gcfg.recover_heading_deg),
                self._window())
            angle = gcfg.track_angle_deg + gcfg.recover_heading_deg
            first = len(self._recent) - len(obs)
            share = None
            for j in rejected:
                result, share = self._offer(rows, j, prior, angle, step, share)
                if result == _APPLIED:
                    n_applied += 1
                    self.outliers -= 1
                    if first + j >= 0:
                        self._recent[first + j] = False
        self._applied = n_applied
        return obs

    def _track_prior(self, odom_pose: np.ndarray) -> np.ndarray | None:
        """The previous estimate moved by the odometry to ``odom_pose`` when that estimate
        was converged and the observations still fit (not lost); None otherwise. (After a
        jump the blob decides until converged again: a prior from a jump was not gated.)"""
        gcfg = self.config.grid
        if (not self._tracking or self._ref is None or self._estimate is None
                or not self._estimate.converged):
            return None
        if sum(self._recent) > gcfg.lost_share * max(len(self._recent), 1):
            return None
        return compose(self._estimate.pose, relative(self._ref, odom_pose))

    def _offer(self, rows: ObservedRows, j: int, prior: np.ndarray | None,
               angle_deg: float, extra_radius: float = 0.0, share: float | None = None
               ) -> tuple[int, float | None]:
        """Apply observation ``j`` of ``rows`` (:meth:`Observer.prepare`) through the
        outlier gate against the whole belief; with a ``prior``, undo it when it lowers the
        prior's hypothesis (heading within ``angle_deg``, position within ``track_radius +
        extra_radius`` [m]) below ``track_gate`` of its share of the peak before (``share``,
        when the caller knows it from the previous offer). Returns ``_APPLIED``,
        ``_OUTLIER`` (the whole belief rejects it) or ``_OFF_TRACK`` (undone: it contradicts
        the tracked pose), and that share now (None without a gate)."""
        gcfg = self.config.grid
        window = self._window()
        gate = sum(self._recent) < gcfg.lost_after
        tracked = prior is not None and gate and gcfg.track_gate > 0.0
        # the sensor model, the update, the tracked share before and after and the undo:
        # one compiled call
        return observe_gated(self.observer, rows, j, self.grid, gcfg, window, gate,
                             prior if tracked else None, angle_deg, extra_radius, share)

    def run(self, log: Log, sensors: tuple[str, ...],
            progress: Callable[[int, int], None] | None = None) -> LocalizationRun:
        """Step through every cycle of ``log``; the run with its :class:`RunInfo`."""
        n, cycles = readings(log, self.laser is not None, self.ring is not None,
                             self.config.grid.cycle_rate)
        if log.scans is not None and len(log.scans) > 2:
            # unseen means a few scans' worth of time or travel without an applied observation;
            # travel in long steps (the 90th percentile): a corrected CARMEN log scans every
            # ~1 m while moving and often while standing, so its median step (Intel from scan
            # 200: 0.30 m) made one ordinary 1 m step "unseen" (94 times) and the reacquiring
            # that follows left 4 % of its cycles converged
            gcfg = self.config.grid
            _, odometer = interpolate_odometry(log.odom, log.scans.stamps_ns)
            self.unseen_limits = (
                max(gcfg.unseen_time * 1e9, UNSEEN_SCANS * np.median(np.diff(log.scans.stamps_ns))),
                max(gcfg.unseen_travel, UNSEEN_SCANS * float(np.percentile(
                    np.diff(odometer), UNSEEN_STEP_PERCENTILE))))
        # /belief snapshots at most every snapshot_period, cropped, within snapshot_budget_mb
        recorder = RunRecorder(n, self.config.grid.snapshot_period, self.started,
                               self.config.grid.snapshot_budget_mb)
        for i, r in enumerate(cycles):
            recorder.begin()
            recorder.record(r.stamp_ns, self.step(r), self.grid)
            if progress is not None:
                progress(i + 1, n)
        info = recorder.info(self.config, sensors, log.start_ns, log.end_ns)
        info.updates, info.outliers = self.updates, self.outliers
        name = log.metadata.get("fuzzyseg.sim", {}).get("world", "localization")
        return LocalizationRun(name, recorder.estimates(), log.ground_truth,
                               self.line_map, recorder.beliefs, info)


class RunRecorder:
    """Collects a run's estimates, CPU time per cycle and belief snapshots (at most one per
    ``snapshot_period`` [s], cropped, ``snapshot_max_mb`` [MB] in all: :mod:`.snapshots`); the
    run's wall and CPU time count from ``started``."""

    def __init__(self, cycles: int, snapshot_period: float,
                 started: tuple[float, float] | None = None,
                 snapshot_max_mb: float = 64.0) -> None:
        self.stamps = np.zeros(cycles, dtype=np.int64)
        self.poses = np.zeros((cycles, 3))
        self.reliability = np.zeros(cycles)
        self.converged = np.zeros(cycles, dtype=bool)
        self.box_x, self.box_y, self.box_t = (np.zeros((cycles, 2)) for _ in range(3))
        self.cycle_cpu = np.zeros(cycles)
        self._snapshots = SnapshotLog(snapshot_period, snapshot_max_mb)
        self._n = 0
        self._c0 = 0.0
        self._wall0, self._cpu0 = started or (time.perf_counter(), time.process_time())

    def begin(self) -> None:
        """A cycle starts (its CPU time is counted from here)."""
        self._c0 = time.process_time()

    def record(self, stamp_ns: int, est: Estimate, grid: PossibilityGrid) -> None:
        """The cycle's estimate; a belief snapshot when one is due."""
        i = self._n
        self.stamps[i] = stamp_ns
        self.poses[i], self.reliability[i], self.converged[i] = est.pose, est.reliability, \
            est.converged
        self.box_x[i], self.box_y[i], self.box_t[i] = est.box_x, est.box_y, est.box_theta
        self._snapshots.offer(stamp_ns, grid.height, grid.cell_size, grid.origin)
        self.cycle_cpu[i] = time.process_time() - self._c0
        self._n += 1

    @property
    def beliefs(self) -> Sequence[BeliefSnapshot]:
        """The belief snapshots kept so far."""
        return self._snapshots.snapshots

    def estimates(self) -> Estimates:
        n = self._n
        return Estimates(self.stamps[:n], self.poses[:n], self.reliability[:n],
                         self.converged[:n], self.box_x[:n], self.box_y[:n], self.box_t[:n])

    def info(self, config: Config, sensors: tuple[str, ...], start_ns: int, end_ns: int
             ) -> RunInfo:
        """The run record: counts, times, the log's span, the parameters in force."""
        n = self._n
        conv = self.converged[:n]
        first = int(np.argmax(conv)) if conv.any() else n
        cpu = self.cycle_cpu[:n]
        return RunInfo(
            cycles=n, cpu_s=time.process_time() - self._cpu0,
            wall_s=time.perf_counter() - self._wall0, log_start_ns=start_ns, log_end_ns=end_ns,
            log_duration_s=(end_ns - start_ns) * 1e-9, sensors=tuple(sensors),
            ms_per_cycle_global=1e3 * cpu[:first].mean() if first > 0 else math.nan,
            ms_per_cycle_tracking=1e3 * cpu[first:].mean() if first < n else math.nan,
            config={k: str(v) for k, v in config.flat().items()})


def localize(log: Log, line_map: LineMap, config: Config,
             sensors: tuple[str, ...] = ("laser", "sonar"),
             progress: Callable[[int, int], None] | None = None,
             initial_pose: tuple[float, float, float, float, float] | None = None
             ) -> LocalizationRun:
    """Global localization of ``log`` in ``line_map`` (frame ``map``) from total ignorance,
    or from ``initial_pose`` ``(x [m], y [m], θ [rad], σ_xy [m], σ_θ [rad])`` when given
    (``PossibilityGrid.around``; the run's ``run_info.extra["start"]`` says so).

    ``sensors``: any of ``"laser"``, ``"sonar"``. Returns one :class:`Estimates` row per
    cycle, a :class:`BeliefSnapshot` at most every ``grid.snapshot_period`` s, and the
    :class:`RunInfo`. ``progress`` is called as ``progress(done, total)``.
    """
    sensors = sensor_names(sensors)
    odometry = log.metadata.get("fuzzyseg.import", {}).get("odometry", "measured")
    if odometry != "measured":
        raise FuzzysegError(f"the log's raw odometry is {odometry}; cannot localize on it")
    use_laser = "laser" in sensors and log.scans is not None and len(log.scans) > 0
    use_sonar = "sonar" in sensors and log.sonar is not None and len(log.sonar) > 0
    if not (use_laser or use_sonar):
        raise FuzzysegError(f"log has no readings of the sensors {', '.join(sensors)}")
    fcfg = config.fusion
    if median_scan_step(log) > fcfg.sparse_step:  # sparse scans: the current scan only
        config = dataclasses.replace(config, fusion=dataclasses.replace(
            fcfg, max_travel=min(fcfg.max_travel, fcfg.sparse_step)))
    localizer = Localizer(line_map, config, log.scans if use_laser else None,
                          log.sonar if use_sonar else None, initial_pose)
    run = localizer.run(log, sensors, progress)
    if initial_pose is not None:
        x, y, theta, sxy, sth = initial_pose
        run.run_info.extra["start"] = (f"initial pose ({x:g} m, {y:g} m, "
                                       f"{math.degrees(theta):.1f}°), σ_xy {sxy:g} m, "
                                       f"σ_θ {math.degrees(sth):.1f}°")
    return run
