"""Every parameter of fuzzyseg, in one place, with its default and unit.

Each pipeline stage has one dataclass; :class:`Config` groups them. A TOML file
(``--config FILE``) overrides any of them by section, and ``--set section.name=value``
overrides single values from the command line::

    [laser]
    delta_max = 0.03      # m

    [grid]
    cell_size = 0.10      # m

Angles are given in degrees where the field name ends in ``_deg``; the code converts.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass, field
from typing import Any

from .errors import FuzzysegError


@dataclass
class SimConfig:
    """The simulated robot, sensors and route (``fuzzyseg simulate``).

    Modelled on the paper's platform (docs/method.md §6): an iRobot ATRV Jr with skid steering, a
    SICK LMS laser (180° forward) and 17 sonars mostly forward and to the sides.
    """

    duration: float = 180.0  # s, log length (the paper's runs are a few minutes)
    seed: int = 0  # -, seeds every random stream (start pose, slip, noise): same seed, same log
    # --- timing
    sim_rate: float = 100.0  # Hz, internal integration rate (>= 50 Hz so arcs integrate exactly)
    odom_rate: float = 50.0  # Hz, /odom and /ground_truth rate (a typical base controller)
    control_rate: float = 20.0  # Hz, the driver's (route follower's) command rate
    # --- robot body and motion (ATRV Jr: ~0.78 x 0.55 m, 4 wheels, skid steering)
    robot_radius: float = 0.45  # m, disc that covers the footprint; the route keeps it clear
    track: float = 0.46  # m, nominal wheel track used by the kinematic (odometry) model
    v_min: float = 0.3  # m/s, cruising speed in tight places (a walking-pace indoor drive)
    v_max: float = 0.6  # m/s, cruising speed in open space
    w_max: float = 0.6  # rad/s, fastest commanded yaw rate (turning in place or in an arc)
    accel: float = 0.5  # m/s^2, forward acceleration limit of the base
    yaw_accel: float = 1.5  # rad/s^2, yaw acceleration limit of the base
    # --- skid-steer slip: true yaw rate = slip(t) x kinematic yaw rate
    slip_mean: float = 0.87  # -, mean of the slip factor (skid steering turns less than commanded)
    slip_std: float = 0.02  # -, stationary std of the slip factor (floor and load vary)
    slip_tau: float = 6.0  # s, correlation time of the slip process (Ornstein-Uhlenbeck)
    odom_slip: float = 0.875  # -, slip factor the odometry assumes (an imperfect calibration)
    lateral_skid: float = 0.08  # s, lateral skid speed per (m/s x rad/s) when arcing, outward
    forward_slip: float = 0.02  # -, wheels turn this fraction more than the ground moves
    encoder_noise: float = 0.01  # m/s, white noise on each measured wheel speed per step
    wheel_scale_std: float = 0.0005  # -, std of each wheel's radius error (fixed per seed)
    # --- laser (SICK LMS)
    laser_beams: int = 181  # -, beams over the field of view (181 = 1°, 361 = 0.5°)
    laser_fov_deg: float = 180.0  # deg, forward field of view
    laser_range_min: float = 0.05  # m, closer readings are invalid
    laser_range_max: float = 8.0  # m, usable range; beyond it no return (inf)
    laser_noise: float = 0.01  # m, Gaussian range noise (SICK LMS ~1 cm)
    laser_dropout: float = 0.01  # -, fraction of beams with no return (NaN) at random
    laser_rate: float = 10.0  # Hz, scans per second
    laser_mount: tuple[float, ...] = (0.2, 0.0, 0.0)  # m, m, rad: laser pose in base_link
    # --- sonar ring (17 Polaroid-style transducers)
    sonar_cone_deg: float = 25.0  # deg, full beam cone
    sonar_range_min: float = 0.15  # m, blanking distance
    sonar_range_max: float = 5.0  # m, beyond it (or no echo) the reading is max range
    sonar_noise: float = 0.02  # -, relative Gaussian range noise (a few %)
    sonar_rate: float = 4.0  # Hz, firings per transducer per second
    sonar_groups: int = 5  # -, transducers fire in this many interleaved groups (no crosstalk)
    sonar_rays: int = 7  # -, rays cast across the cone to find the nearest echo
    sonar_incidence_deg: float = 8.0  # deg, max ray-to-normal angle of a direct echo (specular)
    sonar_multipath: float = 0.15  # -, probability that a specular miss returns a long echo
    # --- route (automatic tour) and its follower
    clearance_margin: float = 0.08  # m, added to robot_radius: the route's hard clearance
    preferred_clearance: float = 1.2  # m, paths are pushed to keep this much where there is room
    route_cell: float = 0.1  # m, planning grid resolution
    waypoint_area: float = 3.0  # m^2, free area per tour waypoint (spreads the tour over rooms)
    lookahead: float = 0.45  # m, pure-pursuit lookahead distance along the path
    turn_in_place_deg: float = 35.0  # deg, heading error above which the robot turns in place


@dataclass
class LaserSegmentConfig:
    """Fuzzy segments from laser scans (docs/method.md §3.1).

    Defaults tuned on simulated office logs (``fuzzyseg_cli.sim``, seeds 1-3, default
    noise); ``benchmarks/bench_segments.py`` measures them (docs/segments-benchmark.md).
    """

    range_max: float = 30.0  # m, returns beyond it are dropped (SICK LMS data sheet: ~30 m usable)
    # --- breakpoint split (Borges & Aldon adaptive threshold): consecutive points further
    # apart than r·sin(Δφ)/sin(λ − Δφ) + 3σ start a new run
    breakpoint_lambda_deg: float = 10.0  # deg, shallowest beam-to-wall incidence still one run
    max_missing_beams: int = 2  # beams; more invalid beams than this in a row split the run
    #   (isolated dropouts are bridged; a doorway or glass pane with no return is not)
    breakpoint_sigma: float = 0.01  # m, range noise allowed for in the threshold (SICK ~1 cm)
    # --- iterative end-point fit
    delta_max: float = 0.04  # m, max point-to-chord distance of a group (4σ of 1 cm noise)
    n_min: int = 10  # -, fewest points (6-8 let through short far pieces with σΔθ > 0.5°)
    end_trim: float = 0.025  # m, an end point this far off its group's line is dropped (2.5σ)
    min_length: float = 0.3  # m, shorter segments are dropped (door frames, clutter)
    # --- uncertainty
    # t1 alone missed the sim's truth in 7 % of matched segments (Student-t promises 5 %),
    # most often on long ones; 1.5 mm brings the support to ~97 %. Real SICK data has a
    # range bias of its own: measure the calibration there and raise this if it falls short
    rho_floor: float = 0.0015  # m, std of a systematic range error no scatter shows (⊕ t1)
    # eq. 7 for laser segments: at extraction a = 0, so t3 = 0; the local map grows a
    # segment's t3 as the robot moves on (fusion.inflate_core_per_m, inflate_support_per_m)


@dataclass
class SonarSegmentConfig:
    """Fuzzy segments from the sonar ring buffer (docs/method.md §3.2).

    Defaults tuned on simulated office logs (``fuzzyseg_cli.sim``, seeds 1-3, default
    noise); ``benchmarks/bench_segments.py`` measures them (docs/segments-benchmark.md).
    """

    buffer_size: int = 20  # -, readings kept per transducer (m): 5 s at 4 Hz, ~2.5 m of travel
    range_threshold: float = 3.0  # m, longer readings are not used (wide cone, multipath)
    delta_max: float = 0.35  # m, max distance between consecutive points (paper's value)
    gap: int = 10  # -, max consecutive outliers while growing a group (paper's value)
    ang_deg: float = 15.0  # deg, max direction change while growing a group (paper's value)
    # "chord": P_w→o_i (P_w: latest member >= delta_max back) against the chord P_1→P_u;
    # "step": P_u→o_i against P_(u-1)→P_u (the paper's test). Range noise turns 0.1 m steps
    # at random: "step" kept half the segments (86 % vs 75 % matching a wall, seeds 1-3)
    ang_test: str = "chord"  # -, which direction the ang test compares (see segments/sonar.py)
    min_points: int = 5  # -, fewest readings (the paper: 4; 5 lifts the match rate 70 -> 75 %)
    min_length: float = 0.3  # m, shorter segments are dropped (the paper's reference value)
    extract_rate: float = 10.0  # Hz, extraction rate when a log has sonar but no laser scans
    # --- uncertainty (eq. 6, 7). t1 alone held the truth in 84 % of matched segments;
    # these bring the support to ~96 % and the core to ~76 % (seeds 1-3, office, 120 s)
    rho_floor: float = 0.0  # m, std of a systematic error no scatter shows (t2 covers it)
    k1: float = 0.003  # -, core half-width of t2 per metre of mean range (eq. 6)
    k2: float = 0.008  # -, support half-width of t2 per metre of mean range (eq. 6)
    k3: float = 0.004  # -, core half-width of t3 per metre travelled by odometry (eq. 7)
    k4: float = 0.01  # -, support half-width of t3 per metre travelled by odometry (eq. 7)


@dataclass
class FusionConfig:
    """Collinearity, fusion and the local fuzzy segment map (docs/method.md §4)."""

    # --- collinearity (docs/method.md §4): both matching degrees above their threshold, and close
    eps_theta: float = 0.2  # -, min M(θ1+tθ1, θ2+tθ2): for equal sets (core = support/2) the
    # centres may differ by up to ~1.2 support half-widths (M = 0.33 at 1.0, 0.21 at 1.2)
    eps_rho: float = 0.2  # -, min M(ρ1+tρ1, ρ2+tρ2) at the overlap: same tolerance for offsets
    gap: float = 0.5  # m, max gap between projections: bridges dropouts, doors stay open
    max_angle_deg: float = 15.0  # deg, hard cap on the orientation difference (wide sonar sets)
    # --- fusion (eq. 11-12)
    k_cap: int = 100  # -, cap of k1 + k2 so that new evidence keeps >= ~1/3 of the weight
    widen_gain: float = 1.0  # -, tρ grows by gain x 2·w1·w2 x (line distance at the overlap):
    # 1 = each part's set widened just enough to cover its own line again
    laser_dominates: bool = True  # -, laser + sonar-only fusion keeps the laser part's line,
    # tρ and ends (sonar adds k): a 25° cone smears ends by ~r·tan(12.5°) and its tρ is ~10x
    # wider, so sonar confirms a laser wall but neither moves, blurs nor extends it
    max_spacing: float = 0.5  # m, segments whose readings average further apart are not
    # fused in (a grazing laser view across a gap joins far points: its extent is not seen)
    # --- local map: dead-reckoning inflation t3 (eq. 7) per metre travelled since update
    inflate_core_per_m: float = 0.02  # m/m, k3: core half-width growth (skid-steer
    # odometry drifts ~2 % of the distance travelled)
    inflate_support_per_m: float = 0.05  # m/m, k4: support half-width growth
    # --- local map: what is dropped
    max_travel: float = 6.0  # m, drop a segment not updated for this much travel (stale)
    sparse_step: float = 0.25  # m, a log whose consecutive scans are farther apart than this
    #   (median odometric step; CARMEN corrected logs 0.45-1.05 m, 10 Hz logs ~0.03 m) is
    #   sparse: its local map holds the current scan's segments only (max_travel capped at
    #   this), because a segment fused from two scans is bent by the odometry's heading error
    #   between them (Intel: 2.6 deg median per step; fused over 6 m, position max 16.7 m),
    #   and its map is extracted with laser.n_min (not global_laser_n_min): a sparse log sees
    #   each place from a handful of scans, too few to outvote clutter (Intel with 6 beams:
    #   position max 12.6 m)
    max_t_rho: float = 0.5  # m, drop a segment whose tρ support half-width exceeds this
    min_length: float = 0.15  # m, drop shorter segments (too short to give an orientation)
    # --- global map (fuzzyseg map)
    place_core: float = 0.01  # m, core half-width added for the pose used to place segments
    place_support: float = 0.03  # m, its support half-width (interpolated pose, timing jitter)
    global_k_cap: int = 5000  # -, k cap in the global map: all scans average, none dominates
    global_min_obs: int = 3  # -, keep only segments fused from >= this many extractions
    global_min_k: int = 20  # -, and from >= this many readings
    global_min_length: float = 0.3  # m, and at least this long
    global_sonar_layer: bool = True  # -, also fuse sonar-only segments among themselves and
    # keep what no collinear laser wall covers as glass: in the joint fusion a laser wall
    # collinear with a window absorbed the pane's sonar segments (laser ends win)
    global_sonar_margin: float = 0.3  # m, a laser wall also covers this much past its ends:
    # the 25° cone smears a wall end by r·tan(12.5°), ~0.2-0.6 m at 1-3 m range
    global_laser_n_min: int = 6  # -, laser.n_min for the map's extraction: 0.5-0.7 m box faces
    # seen only from 4-7 m give 5-9 points a scan (1° beams), never laser.n_min = 10; the map
    # averages hundreds of views and drops what fewer than global_min_obs scans back


@dataclass
class GridConfig:
    """The 2½-D fuzzy possibility grid (docs/method.md §5) and the localization loop."""

    cell_size: float = 0.10  # m, grid resolution (the paper's 10 cm)
    belief: str = "hypotheses"  # -, "hypotheses": two disjoint heading trapezoids per cell
    #   (a corridor's two directions both survive at one cell; docs/method.md); "paper": the
    #   paper's one trapezoid per cell
    margin: float = 0.5  # m, grid = map bounding box grown by this on every side
    # --- sensor model (observe)
    laser_range: float = 8.0  # m, laser walls farther than this are not visible (capped by log)
    sonar_range: float = 5.0  # m, sonar walls farther than this are not visible (capped by log)
    visibility_bins: int = 240  # -, angular bins of the per-cell line-of-sight sweep
    visibility_slack: float = 0.35  # m, a map segment visible from the cell centre counts as
    #   visible from every cell this close: the sensors sit up to ~0.3 m off the robot centre
    #   and the robot may be anywhere in its cell (seeing through a doorway from its edge)
    range_slack: float = 0.5  # m, visibility range beyond the sensor's maximum range
    obs_floor: float = 0.15  # -, bias of S(.|r): possibility a cell keeps if r matches nothing
    obs_full_length: float = 0.6  # m, an observed segment this long or longer has the floor
    #   obs_floor; a shorter one is discounted (possibilistic discounting, π' = max(π, 1 − r)
    #   with reliability r = length / obs_full_length): its floor is 1 − (1 − obs_floor)·r,
    #   so a short segment of clutter missing from the map (chairs, door leaves, people)
    #   cannot knock the true pose down as far as a wall can (0 = every segment has the
    #   floor obs_floor). Intel: position max 3.17 m without, 0.575 m with; the simulated
    #   benchmarks and Olin are unchanged (their observed segments are longer)
    rho_core_min: float = 0.03  # m, floor on the core half-width of t_rho (unmodelled error)
    rho_support_min: float = 0.10  # m, floor on the support half-width of t_rho
    heading_core_min_deg: float = 1.0  # deg, the belief's heading core never narrows below
    heading_support_min_deg: float = 4.0  # deg, ... nor its support (re-seen walls are not
    #   independent evidence; a collapsed heading set loses the true pose on the next slip)
    heading_core_map_deg: float = 1.0  # deg, added core of induced headings (map imprecision)
    heading_support_map_deg: float = 4.0  # deg, added support of induced headings
    cell_spread: float = 1.0  # -, share of the cell's half-diagonal added to tρ: how far
    #   from its cell's mass position the robot may be
    observation_range: float = 8.0  # m, observed segments are cut to this distance from the
    #   robot: a segment fused along a long wall carries the drift of that walk at its far
    #   end (0 = no cut)
    extent_margin_rel: float = 0.0  # m/m, ... plus this share of the observed length (0: the
    #   observation_range cut already removes the drifted far ends of long segments)
    extent_margin: float = 0.8  # m, observed endpoints may overhang the map segment this much
    #   (fused local-map segments overshoot corners and doorways by up to ~0.5 m)
    collinear_gap: float = 1.2  # m, the extent check spans collinear map segments this close
    collinear_offset: float = 0.15  # m, ... whose midpoints are this close to its line ...
    collinear_angle_deg: float = 5.0  # deg, ... and which are this parallel: a SLAM or
    #   occupancy-grid map breaks one wall into pieces a few degrees and ~10 cm apart, and a
    #   wall seen across such a break fits only a pose shifted along it (Intel with 3 cm /
    #   1°: cycles up to 0.75 m off; the simulated benchmarks and Olin are unchanged)
    # --- update
    sonar_heading_extra_deg: float = 8.0  # deg, added to a sonar observation's heading set:
    #   sonar lines are off by 1.3° rms and biased at corners; with 0 they pulled the office
    #   heading mean from 0.2° (laser alone) to 0.36°, with 8 to 0.24° and boxes shrank
    sonar_min_length: float = 0.6  # m, shorter sonar segments are not applied: at 0.3-0.5 m
    #   they are mostly echoes off corners and door edges that match no wall (office seed 2)
    window_threshold: float = 2e-3  # -, cells below this height (and bias; > bias_floor) are
    #   negligible:
    #   observations and updates work only in the rectangle around the others (tracking)
    window_margin: int = 3  # cells, margin of that rectangle
    bias_floor: float = 1e-3  # -, no cell's bias drops below this: every cell stays recoverable
    height_floor: float = 1e-6  # -, heights never drop below this (float32 underflow)
    strongest_first: bool = True  # apply a cycle's observations in order of readings fitted
    outlier_gate: float = 0.5  # -, an observation whose product with the belief peaks below
    #   this everywhere is an outlier and is not applied (a truly lost robot still recovers:
    #   the gate is relative to the belief, and the bias lets other cells rise)
    lost_after: int = 15  # -, once this many of the last lost_window observations were
    #   outliers, the belief is what is wrong: observations are applied regardless until the
    #   share falls (a lost robot recovers; a wrong early peak does not shut out the evidence)
    lost_window: int = 30  # -, observations in that count
    lost_share: float = 0.25  # -, a cycle is not converged while more than this share of the
    #   last lost_window observations were gated out as outliers (1 = never): observations
    #   that stop fitting mean the pose is wrong, however compact the blob (Intel from scan
    #   100: 5 of 11 cycles converged while > 0.5 m or 15 deg off are no longer flagged, 6 of
    #   713 good ones lose the flag)
    conflict_to_bias: float = 0.5  # -, share of the conflict (1 - max before normalising) added
    #   to every cell's bias (the paper: all of it; half keeps one bad sonar echo from flattening
    #   a converged belief, tuned on office/lab seeds 0-2)
    update_min_d: float = 0.10  # m, apply observations only after moving this far (AMCL-like)
    update_min_a_deg: float = 5.0  # deg, ... or after turning this much
    nomotion_period: float = 0.25  # s, until the first fix a robot at rest is updated this
    #   often (AMCL's nomotion update), and once tracking once when it comes to rest short of
    #   update_min_d / update_min_a_deg; 0 = only after moving (the paper). The
    #   Olin bag stands still for its first 10.7 s: converged at 16.2 s without, 6.2 s with
    #   (min_updates reached by standing updates: docs/method.md §5.7); range >= 0
    # --- predict (blur per applied motion)
    blur_min: float = 0.01  # m, minimum position blur per predict, owed until it adds up to a
    #   cell (never sharpen by motion alone)
    blur_per_rad: float = 0.0  # m/rad, position blur per radian turned (AMCL's alpha4,
    #   translation error from rotation). Measured: 0.10 m/rad (the CARMEN logs' per-step
    #   error of 4-5 cm on turns in place) made the simulated corridor's max 0.20 -> 0.33 m
    #   (seed 0) and 0.39 -> 0.70 m (seed 3), Intel's 0.41 -> 0.86 m and Seattle's 31 -> 40 m;
    #   0.05 was between. The heading widening per radian turned stays (heading_*_per_rad)
    blur_per_m: float = 0.05  # m/m, position blur per metre travelled (odometric length error
    #   is a few %; 0.10 let corridor plateaus grow 0.6 m per metre, errors up to 1.9 m)
    heading_blur_min_deg: float = 0.5  # deg, minimum heading widening per predict
    heading_core_per_rad: float = 0.10  # rad/rad, core widening per radian turned (slip)
    heading_support_per_rad: float = 0.25  # rad/rad, support widening per radian turned (skid
    #   steering: true yaw rate differs from odometry by up to ~20 %)
    heading_per_m_deg: float = 2.0  # deg/m, heading widening per metre travelled
    # --- estimate
    track_radius: float = 0.5  # m, once converged, the estimate is the prior-consistent
    #   hypothesis (grid/estimate.py "Tracking"): the cells this close to the previous
    #   estimate moved by odometry (the prior) that hold its heading; with none the estimate
    #   jumps to the highest blob and is not converged (0 = always the highest blob)
    track_angle_deg: float = 30.0  # deg, a cell holds the prior's heading when a heading
    #   hypothesis' core comes this close to it (its heading is then the core's nearest to
    #   the prior's); the CARMEN logs' odometry errs up to 19 deg in one step (Belgioioso)
    track_level: float = 0.1  # -, ... and that hypothesis reaches this share of the highest
    #   cell: the prior's hypothesis is kept while it stands at all, the estimate not
    #   converged while it is below peak_threshold (another place beats it). Chosen by
    #   leaving one log out over Intel, Freiburg 101, Seattle, Belgioioso (all starts): 0.1
    #   against 0.3 helped Intel (from 100: max 7.06 -> 0.63 m) and Freiburg (from 0: 1.56 ->
    #   0.57 m, from 100: 1.42 -> 0.60 m), left Seattle and Belgioioso unchanged
    track_along_ratio: float = 2.0  # -, once the blob jumps away from the prior, along the
    #   prior's hypothesis' cells whose weighted spread along their principal axis is this
    #   many times that across it (a corridor's plateau) the position along it is the prior's
    #   clamped into their extent (0 = off; docs/method.md 5.7 "Along the prior's plateau"):
    #   Intel from 100 position max 0.63 -> 0.53 m, Freiburg from 0 0.56 -> 0.53 m, the other
    #   CARMEN starts and the simulated corridors unchanged; also along the blob (while it
    #   agrees with the prior) took simulated corridor seed 0 from 0.20 to 0.35 m: not done
    track_gate: float = 0.5  # -, while tracking, an observation that would lower the prior's
    #   hypothesis (``track_level`` and up) below this share of its height before it, relative
    #   to the peak, is not applied (gated against the tracked pose, not only against the
    #   whole belief) and counts as an outlier (0 = off). Belgioioso from 0 / 100, scan 186:
    #   one wall seen with a 138 deg turned hypothesis at the same place took the true pose
    #   from 1.0 to 0.15 of the peak, and the estimate flipped (docs/method.md 5.7)
    recover_share: float = 0.9  # -, while tracking, when the observations not applied (outlier
    #   gate or track_gate) hold more than this share of an update's readings (k), and are at
    #   least recover_min, the odometry of the step is taken as wrong: every heading set is
    #   widened by recover_heading_deg, every position by the step's length, and the rejected
    #   observations are offered again (1 = off). Seattle from 0, scan 26 -> 27: the odometry
    #   freezes while the robot turns 80.6 deg and 4 of 4 observations fit nowhere. At 0.5 it
    #   also fired on Belgioioso's scan 186 (3 of 5 segments the map lacks, odometry right)
    #   and the widened belief let them pull the pose 1.2 m / 45 deg off
    recover_min: int = 2  # -, ... at least this many observations not applied
    recover_heading_deg: float = 90.0  # deg, heading widening (core and support) of that
    #   re-prediction: the largest turn an odometry step is assumed to miss
    standing_fit: float = 0.3  # -, a scan taken while the odometry has not moved at all since
    #   the last update is not processed (update_min_d); converged then needs segments holding
    #   this share of its readings (k) to match a map segment at the estimate (refine's
    #   matching; 0 = off). Seattle from 0, scan 27: the odometry froze while the robot
    #   turned 80.6 deg, and the standing estimate was flagged converged 80.9 deg off
    refine: bool = True  # -, once converged, refine the pose by weighted least squares of the
    #   observed segments against the map segments they match (grid/refine.py)
    refine_prior: float = 0.05  # m, the refinement's prior on the grid's position (a corridor
    #   says nothing along it: the shift there stays near zero)
    refine_prior_deg: float = 2.0  # deg, its prior on the grid's heading
    refine_max_shift: float = 0.3  # m, a refinement that would move the pose farther is not
    #   applied (the match is then doubtful)
    refine_max_turn_deg: float = 5.0  # deg, ... or turn it farther
    peak_threshold: float = 0.8  # -, cells above this height form the region of highest poss.
    box_threshold: float = 0.05  # -, cells (and headings) above this possibility span the box
    reliability_threshold: float = 0.5  # -, converged needs at least this reliability
    min_updates: int = 25  # -, never converged before this many updates (~2.5 m or ~2 turns of
    #   motion): a single view of a symmetric building can single out a wrong place
    standing_span: float = 2.0  # s, a robot at rest since its first update, whose repeated
    #   views are not new evidence, converges before min_updates once every update of this
    #   span gave a converged estimate of one hypothesis (docs/method.md §5.7 "Standing fix");
    #   0 = min_updates only. Olin: converged at 2.3 s instead of 6.2 s; 180 standing
    #   simulations: the same fixes as min_updates for any span of 0-4 s; 2.5 times the 0.8 s
    #   a wrong fix held while a robot turned (office seed 1); range >= 0
    rival_distance: float = 1.0  # m, a cell this far from the peak blob is a rival hypothesis
    rival_ratio: float = 0.5  # -, converged needs every rival below this share of the peak
    blob_size: float = 1.0  # m, converged needs the peak region to fit in this square
    peak_area_ref: float = 0.25  # m^2, a peak region up to this area costs no reliability
    # --- loop
    cycle_rate: float = 10.0  # Hz, cycle rate when the log has no laser scans
    snapshot_period: float = 1.0  # s, at most one /belief snapshot per this period
    snapshot_budget_mb: float = 256.0  # MB, the /belief snapshots of a run hold at most about
    #   this much (each cropped to where the belief has mass; past the budget every other one
    #   is dropped and the period doubles: snapshots.py); the Infinite Corridor's 4.8 M cells
    #   at 1 s over 1,941 scans would have kept 37 GB
    unseen_time: float = 1.0  # s, no applied observation for longer than this: the robot is
    unseen_travel: float = 0.5  # m, ... or for more odometric travel than this: unseen, its
    #   estimates (odometry only, at the scan period, growing box) are not converged
    reacquire_updates: int = 10  # -, after being unseen, converged again only after this many
    #   grid updates with an applied observation (a kidnapped robot's first fix may be wrong)
    converged_max_outliers: float = 0.25  # -, not converged while more than this share of
    #   the last lost_window observations were outliers (what the robot sees is not where
    #   the belief puts it: kidnapped office robot, 47 cycles 4-5 m off without this)
    # --- resources
    max_memory: float = 0.0  # bytes, budget for the grid and its sensor model (0 = half of
    #   the machine's RAM): a larger grid is refused before it is allocated (--max-memory)


@dataclass
class Config:
    """All parameters, one section per pipeline stage."""

    sim: SimConfig = field(default_factory=SimConfig)
    laser: LaserSegmentConfig = field(default_factory=LaserSegmentConfig)
    sonar: SonarSegmentConfig = field(default_factory=SonarSegmentConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    grid: GridConfig = field(default_factory=GridConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return dataclasses.asdict(self)

    def flat(self) -> dict[str, str]:
        """``section.name`` -> value as a string (for MCAP metadata)."""
        return {f"{s}.{k}": str(v) for s, sec in self.to_dict().items() for k, v in sec.items()}


# Allowed ranges (inclusive unless noted) by ``section.name``; "(" excludes the bound.
# Every other number must be finite and >= 0 (tuples, e.g. mounts: finite).
POSITIVE = "(0"
RANGES: dict[str, tuple[str | float, float]] = {
    **{f"sim.{n}": (POSITIVE, math.inf) for n in (
        "duration", "sim_rate", "odom_rate", "control_rate", "robot_radius", "track",
        "laser_beams", "laser_fov_deg", "laser_range_max", "laser_rate", "sonar_cone_deg",
        "sonar_range_max", "sonar_rate", "sonar_groups", "sonar_rays", "route_cell",
        "waypoint_area", "lookahead", "slip_mean", "odom_slip", "v_max", "w_max", "accel",
        "yaw_accel", "slip_tau")},
    "sim.laser_fov_deg": (POSITIVE, 360.0), "sim.laser_dropout": (0.0, 1.0),
    "sim.sonar_multipath": (0.0, 1.0), "sim.sonar_cone_deg": (POSITIVE, 180.0),
    **{f"laser.{n}": (POSITIVE, math.inf) for n in ("range_max", "n_min")},
    "laser.n_min": (2, math.inf), "laser.breakpoint_lambda_deg": (POSITIVE, 90.0),
    **{f"sonar.{n}": (POSITIVE, math.inf) for n in ("buffer_size", "extract_rate",
                                                     "range_threshold")},
    "sonar.min_points": (2, math.inf), "sonar.ang_deg": (0.0, 180.0),
    "fusion.eps_theta": (0.0, 1.0), "fusion.eps_rho": (0.0, 1.0),
    "fusion.max_angle_deg": (0.0, 180.0), "fusion.k_cap": (1, math.inf),
    "fusion.global_k_cap": (1, math.inf),
    "grid.cell_size": (POSITIVE, math.inf), "grid.visibility_bins": (1, 100_000),
    "grid.cycle_rate": (POSITIVE, math.inf), "grid.snapshot_period": (POSITIVE, math.inf),
    "grid.lost_window": (1, math.inf), "grid.blob_size": (POSITIVE, math.inf),
    **{f"grid.{n}": (0.0, 1.0) for n in (
        "obs_floor", "window_threshold", "bias_floor", "height_floor", "outlier_gate",
        "conflict_to_bias", "peak_threshold", "box_threshold", "reliability_threshold",
        "rival_ratio", "cell_spread", "converged_max_outliers", "track_level", "track_gate",
        "recover_share", "standing_fit")},
    "grid.nomotion_period": (0.0, math.inf), "grid.track_along_ratio": (0.0, math.inf),
    "grid.standing_span": (0.0, math.inf),
    "grid.recover_min": (1, math.inf), "grid.recover_heading_deg": (0.0, 180.0),
    "grid.height_floor": (POSITIVE, 1.0), "grid.peak_threshold": (POSITIVE, 1.0),
}
_ASCII_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?", re.ASCII)
_ASCII_INT = re.compile(r"[+-]?\d+", re.ASCII)


def _check_range(where: str, value: Any) -> Any:
    """``value`` if it is finite and within ``where``'s range, else a one-line error."""
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float):
            continue
        if not math.isfinite(v):
            raise FuzzysegError(f"parameter {where}: {v!r} is not a finite number")
    if isinstance(value, tuple) or isinstance(value, bool) or not isinstance(value, int | float):
        return value
    lo, hi = RANGES.get(where, (0.0, math.inf))
    low_ok = value > 0 if lo == POSITIVE else value >= lo
    if not low_ok or value > hi:
        lo_text = "> 0" if lo == POSITIVE else f">= {lo:g}"
        hi_text = f" and <= {hi:g}" if math.isfinite(hi) else ""
        raise FuzzysegError(f"parameter {where}: {value!r} is out of range (must be "
                            f"{lo_text}{hi_text})")
    return value


def _coerce(section: str, name: str, current: Any, value: Any) -> Any:
    return _check_range(f"{section}.{name}", _convert(section, name, current, value))


def _convert(section: str, name: str, current: Any, value: Any) -> Any:
    where = f"{section}.{name}"
    if isinstance(value, str) and not isinstance(current, str | bool) and current is not None:
        # plain ASCII numbers only: no "1_0", no unicode digits, no "inf" / "nan"
        items = [v.strip() for v in value.strip().strip("()[]").split(",") if v.strip()] \
            if isinstance(current, tuple) else [value.strip()]
        kind = current[0] if isinstance(current, tuple) and current else current
        pattern = _ASCII_INT if isinstance(kind, int) and not isinstance(kind, bool) \
            else _ASCII_FLOAT
        if not all(pattern.fullmatch(v) for v in items):
            raise FuzzysegError(f"parameter {where}: cannot use {value!r} "
                                f"(expected {type(current).__name__}, plain digits)")
    try:
        if isinstance(current, bool):
            if isinstance(value, str):
                if value.lower() in ("1", "true", "yes", "on"):
                    return True
                if value.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError
            return bool(value)
        if isinstance(current, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(current, float):
            v = float(value)
            if math.isnan(v):
                raise ValueError
            return v
        if isinstance(current, tuple):
            if isinstance(value, str):  # "0.2,0,0", or as printed: "[0.2, 0.0, 0.0]", "(…)"
                value = [v.strip() for v in value.strip().strip("()[]").split(",") if v.strip()]
            return tuple(type(current[0])(v) for v in value) if current else tuple(value)
        return type(current)(value) if current is not None else value
    except (TypeError, ValueError):
        raise FuzzysegError(f"parameter {where}: cannot use {value!r} "
                            f"(expected {type(current).__name__})") from None


def _did_you_mean(word: str, known: set[str], prefix: str = "") -> str:
    """``"; did you mean 'x'?"`` for the closest known name, or ``""``."""
    close = difflib.get_close_matches(word, sorted(known), n=1, cutoff=0.6)
    return f"; did you mean {prefix}{close[0]}?" if close else ""


def apply_overrides(config: Config, overrides: dict[str, dict[str, Any]]) -> Config:
    """Return a copy of ``config`` with ``{section: {name: value}}`` applied, checked."""
    sections = {f.name for f in dataclasses.fields(config)}
    out = dataclasses.replace(config)
    for section, values in overrides.items():
        if section not in sections:
            hint = _did_you_mean(section, sections)
            raise FuzzysegError(f"unknown parameter section {section!r}{hint} "
                                f"(known: {', '.join(sorted(sections))})")
        if not isinstance(values, dict):
            raise FuzzysegError(f"parameter section {section!r} must be a table")
        sec = getattr(out, section)
        names = {f.name for f in dataclasses.fields(sec)}
        changes = {}
        for name, value in values.items():
            if name not in names:
                raise FuzzysegError(f"unknown parameter {section}.{name}"
                                    f"{_did_you_mean(name, names, section + '.')}")
            changes[name] = _coerce(section, name, getattr(sec, name), value)
        setattr(out, section, dataclasses.replace(sec, **changes))
    return out


def parse_set_options(items: tuple[str, ...] | list[str]) -> dict[str, dict[str, str]]:
    """Turn ``["grid.cell_size=0.05", ...]`` into ``{"grid": {"cell_size": "0.05"}}``."""
    out: dict[str, dict[str, str]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not name:
            raise FuzzysegError(f"--set {item!r}: expected section.name=value")
        out.setdefault(section, {})[name] = value.strip()
    return out
