"""Laser motion detection after Katz et al. (2008): a return is dynamic when earlier scans,
compensated for ego-motion, saw free space where it now lies.

For each of a few earlier scans, the current returns are put into that scan's laser frame
(``prev_T_cur = odom_T_prev^-1 ∘ odom_T_cur``). A return at distance ``r_q`` and bearing
``θ_q`` from the earlier sensor position falls on the earlier beam nearest ``θ_q``; the
earlier scan's range there, ``r_prev``, is the minimum over that beam and its
``neighbour_beams`` neighbours on each side (so that an earlier beam grazing the edge of an
object never counts as having passed through it: conservative at occlusion boundaries).
With ``d = r_prev - r_q`` and the range noise ``σ = sqrt(σ(r_prev)² + σ(r_q)²)``,
``σ(r) = range_sigma_m + range_sigma_fraction * r``, the earlier beam

- passed through the spot (free then, now occupied: evidence of motion) with probability
  ``p_pass = Φ((d - free_margin_m) / σ)``;
- ended well before it (the spot was occluded, nothing is known) with probability
  ``p_occl = Φ((-d - free_margin_m) / σ)``;
- ended at it (occupied then and now: evidence of a static return) with the rest,
  ``p_same = 1 - p_pass - p_occl``.

This is a soft inverse sensor model: the earlier scan contributes the expected log-odds
``p_pass * logit(p_hit) + p_same * logit(p_static)``, and the evidence of the earlier scans is
summed with the prior's log-odds; ``P(dynamic) = expit(sum)``. Returns that an earlier scan
could not see (outside its field of view, nearer than its minimum range) get nothing from it,
so with no usable earlier scan P stays at the prior. ``free_margin_m`` keeps vegetation and
range jitter below it from counting as motion.

No-return beams (+inf): the beam went on to ``range_max_m`` (or ``no_return_range_m`` when the
scan has no finite maximum) without hitting anything, so the spot was free if it is nearer than
that. But a no-return is weaker evidence than a far return: dark, wet or glancing surfaces
absorb the beam, and the maximum range is nominal. So it counts with ``logit(p_no_return)``
(< ``logit(p_hit)``), and it never counts as "occupied then".

Objects moving straight away from the sensor are invisible to this test: the earlier return
on the object lies in front of the current one, so the current spot was occluded then (the
lead car driving ahead in the ego's lane, a pedestrian walking away). A second test
(``receding_log_odds``, on when ``max_object_speed_mps > 0``) looks for the trail such an
object leaves: on the current return's beam, each earlier scan r has a *vacated* return (the
current beams around its bearing now reach beyond it) ``gap_r`` in front of it, with
``gap_r = v * lag_r`` for one speed ``v`` over all the earlier scans (evidence kept over a few
scans, not one pair). A first version judged each earlier scan alone (any vacated return up to
``max_object_speed_mps * lag`` in front); on the simulated campus it flagged 1.7 % of the
returns on buildings, walls and parked cars (0.02 % without it) and took the confirmed false
positives from 409 to 1876.
Measured with ``tests/tracking/diagnose_false_tracks.py``, which replays the simulator for
what each beam hit, the vacated earlier returns on static things were mostly mixed pixels
(a lone point between an edge and the wall behind, gone in the next scan) and the background
revealed behind objects crossing the beams (the occluder's gap does not grow with the lag),
then vegetation; grazing walls were few. So mixed pixels never count as vacated, the gaps
must fit one speed within ``recede_tolerance_m + recede_tolerance_fraction * gap`` over at
least ``min_receding_scans`` earlier scans, and an earlier scan that saw the spot occupied
(when the fitted motion says it should have been clear) vetoes it. Measured on simulated
120 s logs (returns within 30 m with P > 0.6, without the test / one-scan version / this one):
buildings, walls and parked cars 0.02 / 1.7 / 0.02 % (campus seed 12), 0.31 / 3.3 / 0.33 %
(crowded seed 5); vegetation 19.6 / 31.0 / 20.2 %; moving agents 22 / 44 / 41 %, 52 / 64 / 60 %.
Confirmed moving MOTA of the front end without / with it: campus seeds 12, 77, 31: 0.351 /
0.557, 0.440 / 0.652, 0.386 / 0.613; crowded seeds 12, 5: 0.505 / 0.547, 0.422 / 0.501
(``tests/tracking/eval_frontend.py``), so it is on by default. Most of the false positives it
still adds are second tracks on moving objects (a walker's two legs apart along the beam, both
now dynamic), a matter for track initiation.

For a whole segment, the mean P is dragged down on cars, whose long sides move along
themselves and get static evidence; ``segment_dynamic_score`` (the k-th largest P of its
returns) is better there, the mean better on 3-6-return pedestrians. Measured on a simulated
campus log (30 s, seed 123; segments of >= 3 returns within 30 m, truth by the Contract 2
rule), share of segments flagged: "mean P > 0.6": moving cars 68 %, pedestrians 52 %, bikes
95 %; "3rd largest P > 0.7": 79 %, 34 %, 95 %; either rule: 79 %, 53 %, 97 %; background
(no object) 0.0 % with every rule (2.4 % / 0.8 % / 2.4 % on an earlier simulator version).

Mixed pixels: a beam whose footprint straddles a depth edge returns a range between the near
and the far surface (a SICK trait, and the simulator's), a lone point in space that earlier
beams saw free, so the free-space test calls it dynamic, at random scans, on the same edge: on
the simulated campus these made most static tracks that became persistent (1-2 return
segments, "redetected" at 30-60 % of scans). A return lying more than ``mixed_pixel_jump_m``
beyond one neighbour beam and more than that before the other (a no-return counts as far) is
taken for a mixed pixel and gets no evidence: P(dynamic) = prior (``mixed_pixel_jump_m`` 0:
off). A true object seen by one beam between a nearer and a farther surface loses that scan's
evidence only. The same rule also catches returns on a surface seen at a grazing angle, whose
range jumps by more than ``mixed_pixel_jump_m`` from beam to beam: there a small error in
bearing (beam quantisation, ego-pose noise) moves the expected range by more than the margin,
so the free-space test is unreliable, and giving them no evidence is intended.

Earlier scans are chosen by age, not by count: with a 37.5 Hz laser the previous scan is 27 ms
old and a pedestrian has moved 4 cm, well inside the margin. The detector keeps a short
buffer and uses, for k = 1..n_previous_scans, the buffered scan whose age is nearest
``k * scan_interval_s`` (among those at least half an interval old and younger than
``max_age_s``).

Chain pooling (``pool_k``; see ``pool_chains``): the free-space and receding tests see motion
only where a surface moves along its normal. Measured per return against the simulator's truth
(``tests/perception/motion_returns.py``, which replays each log for what every beam hit;
returns within 30 m, P > 0.6), the largest miss on the simulated campus was the long side of a
moving car: it moves along itself, so each of its returns lies where the earlier scans saw the
same side and gets *static* evidence (recall on moving cars 0.39, pedestrians 0.63, bikes 0.67
on campus seed 12; a car driving beside the ego at its speed on the datmo bags is the same
case). The car's ends carry the motion, and one rigid object has one motion state: after the
per-return evidence, every return of a chain (consecutive returns closer than ``pool_gap_m``)
whose ``pool_k``-th largest P exceeds ``pool_min_p`` gets at least that P. Per-return precision
/ recall over the five held-out logs (campus 12, 77, 31, crowded 12, 5) without -> with it:
0.952/0.409 -> 0.957/0.731, 0.923/0.508 -> 0.927/0.740, 0.867/0.507 -> 0.871/0.705,
0.781/0.437 -> 0.796/0.637, 0.900/0.601 -> 0.908/0.769; scenery (buildings, walls, parked
cars, trunks, poles, stopped agents) flagged 0.32 -> 0.55 % of its returns on average. With
``pool_min_p`` 0.6 the scenery share doubled on crowded seed 5 (0.41 -> 0.83 %): building and
parked-car chains with three spurious returns at P 0.6-0.7 spread to the whole facade; true
moving ends are mostly at P > 0.85, so 0.7 keeps nearly all the recall (0.773 -> 0.770 there).
A cap on the chain's extent (5-7 m, a car's size) cost recall on campus (cars chained to
their surroundings) and was left out. Confirmed moving MOTA (``tests/tracking/eval_frontend.py``)
with the tracker starting tracks from mean P only: campus 12, 77, 31, crowded 12, 5 without ->
with it 0.648 -> 0.712, 0.673 -> 0.699, 0.680 -> 0.710, 0.617 -> 0.637, 0.574 -> 0.540 (crowded
5 lost to second tracks on moving walkers, 694 -> 1159 false observations); datmo overtakes
RMS 0.28 -> 0.14 m. Since the tracker also starts tracks from segments whose 3rd largest P
reaches 0.7 (``init_rule_dynamic``, the same test on segments instead of chains), tracking is
identical with and without pooling; the pooled P still serves every other consumer of
per-return P(dynamic) (scan odometry's static returns, the Redetected observation).

Slow movers, occlusion, odometry error (``margin_per_rad_m`` is on by default,
``long_lags_s`` and ``max_parallax_rad`` are off because through the tracker they did not raise
MOTA on held-out logs). Measured per return
(``tests/perception/motion_returns.py``, 120 s simulated logs, returns within 30 m, P > 0.6):

- Slow movers: a car at 0.3-0.6 m/s moves 5-27 cm within the default lags (0.15-0.45 s), less
  than the free margin, so its leading face looks static; per-return recall on such cars is 0.27
  (campus seed 12; 0.48 at 0.6-1 m/s). ``long_lags_s`` adds earlier scans by age (e.g. 0.9 s):
  0.55 and 0.61 with one at 0.9 s.
- Re-acquired walkers: in the first 10 scans after a walker reappears from behind an occluder,
  70 % of its returns get no evidence at all (every earlier scan's beam ended on the occluder in
  front: "occluded"), 27 % in scans 10-40 (17 % for walkers not re-acquired), so the mean P of
  their returns reaches the track-start threshold (0.6) in 14 % and 50 % of those scans (crowded
  seed 5). An earlier scan 0.9 s old often saw the spot before the occluder covered it: 22 % and
  56 %, and 61 -> 71 % over scans 40-100.
- Odometry error while turning: until session 6 the simulator slid the ego's rear axle sideways
  in turns (/odom off by up to 0.3 m per 0.27 s there), and ``margin_per_rad_m`` (free margin
  added per radian the ego turned since the earlier scan) at 1.5 m/rad hid most of the scenery
  it flagged. With the ego now moving as a car (sim/agents.py; /odom off by <= 1.1 cm per
  0.27 s in turns, campus 12, 77, 31, crowded 5) scenery flagged per return fell from 0.50 % to
  0.16 % (mean) at margin 0, and the margin no longer changes it (0.16 % at 1.5). Through the
  tracker (confirmed moving MOTA, mean of those four logs) margin 0 / 0.5 / 1.5: 0.676 / 0.684 /
  0.678, false positives 1485 / 1287 / 1332; on the datmo overtakes bag (real odometry, tracker
  seed 0) the red car's box RMS 0.230 / 0.135 / 0.248 m. The lead of 0.5 is within the noise;
  it is the default.
- Every added earlier scan costs on vegetation: the simulator drops 25 % of a bush's leaves at
  random in every scan, so each earlier scan is one more independent chance that a beam passed
  through where a leaf now is. Four earlier scans (0.15, 0.3, 0.45, 0.9 s): bushes flagged
  0.20 -> 0.25 (campus 12); three at 0.15, 0.45, 0.9 s (``n_previous_scans`` 1, ``long_lags_s``
  [0.45, 0.9]): 0.19, recall 0.731 -> 0.787 / 0.769 -> 0.811 (campus 12 / crowded 5), precision
  0.957 -> 0.935 / 0.908 -> 0.891 (the loss: recently stopped agents and parked cars beside the
  ego seen from 2-4 m further back). ``max_parallax_rad`` (no evidence from an earlier scan that
  saw the spot from a direction more than that off the current one) removes the parked-car cases
  but costs near walkers' recall (crowded 5: 0.811 -> 0.761 at 0.35 rad).
- Through the tracker (``tests/tracking/eval_frontend.py``, confirmed moving MOTA, campus 12, 77,
  31, crowded 12, 5): margin_per_rad_m 0: 0.703, 0.713, 0.712, 0.612, 0.564; with the 0.9 s lag
  and margin_per_rad_m 1.5: 0.692, 0.726, 0.722, 0.616, 0.548 (moving tracks ending persistent
  0.766, 0.768, 0.864, 0.791, 0.647 -> 0.750, 0.849, 0.848, 0.855, 0.686; static 0.043, 0.073,
  0.097, 0.077, 0.073 -> 0.078, 0.082, 0.091, 0.063, 0.073); lags 0.15/0.45/0.9 s: 0.733, 0.692,
  0.670, 0.625 (first four). The recall gained mostly shows as more tracks, false ones included.
- Re-measured after the session-10 withhold rule (session 11, helper PERS; tracker input recorded
  with the option, ``tests/tracking/pers_record.py``, then ``replay_seeds.py``, tracker seeds 0-3,
  campus 12/77/31 + crowded 5/12): shipped MOTA 0.708, IDF1 0.713, misses 2505, false positives
  316 per log, moving tracks ending persistent 0.780, static clutter 0.040; ``long_lags_s`` [0.9]
  0.698, 0.711, 2350, 535, 0.783, 0.052 (crowded 12 0.676 -> 0.636, false positives 427 -> 836);
  [0.6] 0.699, 0.713, 2339, 535, 0.790, 0.057; [0.9] with ``max_parallax_rad`` 0.35 0.700,
  0.711, 2341, 524, 0.787, 0.055; later, with the persistency's young-track verdict and the
  other helpers' tracker changes: shipped 0.709, 0.716, 2512, 291, 0.814, 0.034 against [0.9]
  0.702, 0.717, 2316, 528, 0.799, 0.050. Still a loss: the withhold rule does not reach the new false
  tracks (whole flagged bushes and just-stopped agents, not small fragments of a tracked object),
  and static clutter goes over the 5 % target. Off.

Speed (the front end's budget is 0.53 ms per scan for everything): what depends on one scan
only is computed once, when it arrives, and kept with it (beam cos/sin per scan geometry,
cached; per beam its window range, range noise and all-no-return flag; its returns that may
count as vacated; its inverse pose), so a scan compared with three later ones is not prepared
three times. The vacated test looks each earlier return up at its centre beam only, against
the current scan's per-beam window minimum, and spreads the vacated fronts to the neighbour
beams with a sliding maximum afterwards (the same result as spreading every return: the max
over a window of a max is the max). The receding test runs only on the returns with a vacated
front in at least ``min_receding_scans`` earlier scans (the others cannot pass it). Poses are
composed as plain floats (no validated records per reference) and ``wrap_angle``'s modulo is
skipped when every angle is already in [-pi, pi). All of it gives the same P(dynamic), bit
for bit, as the straightforward version (checked on 120 s simulated logs) at about 60 % of
its CPU time.

Compiled (numba, ``cache=True``; session 6): after the above, the cost was numpy's per-call
overhead on arrays of a few hundred returns, so the per-scan tables (``_scan_kernel``), the
forward test up to the normal CDF (``_forward_kernel``; scipy's ``ndtr`` stays one vectorised
call, libm's erf differs from it in the last bit), the free-space sum, the vacated search,
the receding test and the chain pooling are loops compiled by numba. Each does the numpy
version's operations in its order, so P(dynamic) is the same bit for bit (compared per kernel
on random scans in ``tests/perception/test_motion_compiled.py``, and over every scan of the
held-out logs crowded seed 5 and campus seed 12, 120 s). On the bench's crowded log the
detector went from 1.1-1.4 to 0.6-0.7 ms per scan (CPU, a loaded machine: see the report of
``trackstamp bench --only frontend``). The numpy paths stay for scans of mixed beam geometry,
``max_parallax_rad`` and explicit ``prev_front_ok``.

Fused (session 7): with the receding test on (the default), everything after the normal CDF
(free-space sum, vacated gaps, receding test, mixed pixels, pooling) is one compiled call
(``_evidence_kernel``, which calls the kernels above), so the per-scan Python between them
(the receding subset's fancy indexing, a dozen conversions and dispatches) is gone. The same
log-odds bit for bit (``tests/perception/test_speed_exact.py``; all observations and tracks of
the held-out 60 s logs campus seed 12 and crowded seed 5 identical). Measured in one process,
alternating, on the bench's crowded log (loaded machine): 0.41 -> 0.32 ms per scan.

One call per scan (session 9; ``fused``, on by default): what was left was the Python around
the kernels (~0.15 ms a scan: the reference choice's ``min`` with a key, pose rows,
concatenations, the normal CDF and the logistic as ufunc calls between kernels), so the whole
update after the stamp check is one compiled call (``_update_kernel``), which calls scipy's own
scalar ``ndtr`` and ``expit`` (``perception.special``; bit for bit the ufuncs' values) on the
entries that are read. Where the scan's beams lie well inside the circle (``beam_edges``), the
beam of a point is found by walking from the last point's beam with two cross products a step
(``_walk_beam``) instead of an ``atan2`` (~1800 a scan), falling back to the ``atan2``
arithmetic within 1e-9 rad of a wedge's edge, far above that arithmetic's rounding; the vacated
test takes the exact ``hypot`` only where the cheap range does not already decide it. The step-
by-step path (``fused = False``) stays as the reference and for the other options. The same
P(dynamic), returns and remembered scans bit for bit (``tests/perception/test_speedp_exact.py``:
synthetic scans with bad input, a simulated campus log, the datmo and leg_tracker bags; every
scan of the 120 s held-out logs campus seed 12 and crowded seed 5; the observations, tracks and
samples of ``trackstamp run`` on those two logs identical). Measured on the 4500 scans of campus
seed 12 (recorded scans and poses, one process, alternating, best of 3, a loaded 2-core
machine): 0.30-0.35 -> 0.18-0.20 ms per scan; the kernel alone 0.154 -> 0.101 ms with the walk.

Session 14 (helper SPEEDO; the same P(dynamic), returns and remembered scans bit for bit,
``tests/perception/test_speedo_exact.py`` and the earlier exactness tests): (1) scipy's ``ndtr`` is
exactly 1.0 from z = 8.29 up and 0.0 from -37.68 down, so the kernel skips the call from 10 / down
from -38.5 (``_ndtr_saturated``; ~40 % of the forward test's entries on the bench's crowded log);
(2) with three earlier scans (the steady state) their tables and returns are put side by side in
the kernel (``_update3_kernel``) instead of by three ``np.concatenate`` calls; (3) each remembered
scan keeps its inverse pose's cos / sin and its beam geometry (looked up three times, by the
three later scans it serves); the records are made without their frozen ``__init__``. Measured
alone on the bench's crowded log (recorded scans and poses, one process each, alternating, best
of 5, a loaded 2-core machine): the kernel 95-98 -> 90 us a scan, ``update`` 150 -> 131-134 us.
Tried and dropped: skipping the exact ``hypot`` where the cheap range already puts both normal
CDF arguments deep in saturation (~35 % of the entries) made the kernel slower (90 -> 104 us: the
cheap range and the branches cost more than the ``hypot`` saved).
Session 15 (helper SPEED), measured, not changed: the unsaturated ``ndtr`` calls (~1,100 a scan
on the bench's crowded log) cost 12-15 ns each through scipy's exported C function, 13-17 us a
scan (~2 % of the front end): a port of cephes' ``ndtr`` into the kernel could save at most about
half of that, against the risk of a last-bit difference from scipy's build; not tried.
Session 20 (helper SPEED7), measured, not kept: that port (cephes' ``ndtr`` / ``erf`` / ``erfc``
with libm's ``exp``, inlined, without the recursion between ``erf`` and ``erfc``) gives scipy's
values bit for bit on 3.1 M arguments (normal, uniform over [-40, 12], a fine grid over [-2, 2]),
but costs 20.1-20.7 against 21.9-23.2 ns a call through scipy's export (a numba loop over 1,100
normal arguments, loaded machine): ~2 us a scan; the time is the arithmetic (an ``exp``, two
rational polynomials, a division), not the call. A vectorised one would need its own ``exp``,
so P(dynamic) would move in the last bit.

Slow movers (session 7, measured, not kept): a car at 0.5 m/s moves 7-22 cm within the lags,
less than ``free_margin_m``, so the newer earlier scans see its leading face where it is now
(static evidence) and outvote the one older scan whose beam passed freely there; on campus
seed 12 only 11-27 % of the scans of cars under 1 m/s reach the track-start rule. Discounting
an earlier scan's static evidence by the older scans' largest ``p_pass`` raised per-return
recall of moving objects by 2-4 points, but flagged scenery seen from another viewpoint
(trunks, poles, parked cars: 0.31 -> 0.44 % on campus 12), and held-out MOTA fell (campus 53
0.718 -> 0.698, crowded 41 0.739 -> 0.715; ``long_lags_s`` [0.9] alone: no gain there, static
tracks persistent over 5 %). A fix wants one speed fitted across lags (as the receding test
does) or the segment's history at track initiation, not a per-return discount.

Slow movers, one speed fitted over the lags (session 8: measured and not
kept, see below; the patch's option names). Per return, the earlier scans whose beam there returned and did not end
well before the spot (the free-space test's ``p_occl <= 0.5``), plus the ``slow_lags_s`` scans
used only here, must number ``slow_min_scans``; their range gaps ``d_r = r_prev - r_q`` must
fit ``d_r = v * lag_r`` (least squares through the origin) within ``slow_tolerance_m +
slow_tolerance_fraction * |d_r|`` each, ``0 < v <= slow_max_speed_mps``; and
the oldest gap must exceed ``slow_min_gap_m`` (default ``free_margin_m``: that scan passed
through the spot). Then the static evidence of the scans whose fitted displacement ``v * lag``
is under the margin is taken back, a ``slow_lags_s`` scan adds its pass evidence, and a scan
whose fitted displacement lies between ``slow_min_gap_m`` and the margin counts as passed.
Scenery gets ``d ~ 0`` from every lag, the oldest included (no gap to fit), and a surface seen
from another viewpoint gives a step (0 at the short lags, large at the old one), which fails
the fit; that is what the session-7 discount let through. Measured (``motion_returns.py``, 120 s logs, returns within
30 m, P > 0.6; mean over campus 12, 77, 31, crowded 5, 12: precision / recall / scenery share
/ (scan, agent) start proxy): off 0.928 / 0.694 / 0.16 % / 0.750; the 3 regular lags only
(the oldest, 0.45 s, must have passed: cars >= 0.67 m/s) 0.928 / 0.699 / 0.16 % / 0.755; with a
0.9 s scan in the fit 0.924 / 0.706 / 0.22 % / 0.758. ``slow_min_gap_m`` 0.15 (cars from
~0.17 m/s) on campus 12 / crowded 12: 0.926 / 0.763 / 0.81 %, 0.885 / 0.684 / 0.15 % (off
0.958 / 0.728 / 0.31 %, 0.883 / 0.664 / 0.14 %); on campus 12 the returns it newly flags are
6228 on moving agents, 5130 on cars crawling at 0.18-0.30 m/s (under the truth's 0.3 m/s, so
counted as "stopped agents"), ~40 on scenery; a minimum fitted speed of 0.3 m/s as well
(tried, removed): 0.944 / 0.750 / 0.53 %, 0.885 / 0.678 / 0.14 %. Slow cars at 0.5-1 m/s relative to the ego on campus
12: recall 0.61 off, 0.69 with the 0.9 s scan, 0.70 with the 0.15 m gap. Walkers barely
change (pedestrian recall 0.718 -> 0.721 on campus 12): their gaps do not grow as one speed
(legs), and most are missed for other reasons (occlusion, crossing the beams).
Through the tracker (``tests/tracking/eval_frontend.py``, confirmed moving MOTA, mean over the
five tuning logs, tracker seeds 0 / 1): off 0.687 / 0.693; regular lags only (seed 0) 0.681;
with the 0.9 s scan 0.683 / 0.694; and ``slow_min_gap_m`` 0.15 0.704 / 0.707 (campus 12, 77,
31, crowded 12, 5 at seed 0: 0.745 -> 0.771, 0.698 -> 0.713, 0.708 -> 0.732, 0.667 -> 0.650,
0.615 -> 0.655; IDF1 0.690 -> 0.704, 0.698 -> 0.711; static clutter ending persistent 2.6 ->
3.5 %, 4.3 -> 4.1 %); with the 0.3 m/s minimum speed 0.689 / 0.692 (the crawling cars it drops
are what the tracker gained on campus 12: misses 1648 -> 2060). On the validation logs
(campus 53, 44, crowded 41; seeds 0 / 1) the 0.15 m version gave no gain: off 0.718 / 0.732,
0.819 / 0.830, 0.739 / 0.735 (mean 0.762), on 0.714 / 0.743, 0.822 / 0.834, 0.728 / 0.729
(0.762); static clutter persistent 2.0 -> 3.3 % (crowded 41 seed 0: 3.9 -> 6.9 %); IDF1 0.725
-> 0.717; moving tracks ending persistent 0.784 -> 0.802. So it was not kept. The slow cars it
adds show up in the per-return figures but are a small share of the tracker's misses. Cost when
on (one more forward test, on the 0.9 s scan): motion detection 0.49 -> ~0.75 ms per scan in
``eval_frontend.py`` on a loaded machine; off, ``P(dynamic)`` is unchanged bit for bit.

Far walkers and the range noise model (session 12, helper WALK; shipped: ``MotionConfig``
``range_sigma_fraction`` 0.003, ``free_margin_m`` 0.2; the class keeps 0.01 / 0.3 for the unit
tests' synthetic scenes). Of the tracks of moving objects that did not end persistent on the
tuning logs (tracker seed 0), most were walkers at 25-32 m (median range 27 m against 17 m for
those that did, segments of median 2 returns) whose segments sat at P(dynamic) 0.50 exactly in
~40 % of their scans: no evidence at all, so NonRedetected. Per lag, on the returns of moving
pedestrians within 30 m (crowded seed 5, first 1500 scans, the simulator's hits; ``/tmp/WALK/
evid.py``): at 0.15 s 53 % "ended at the spot" (98 % of those on the walker's own earlier
returns: it moved less than the margin), 29 % passed, 17 % occluded; beyond 15 m each lag was
occluded in 25-48 % (the window's nearest return on other agents 53-60 %, scenery 16-25 %,
mixed pixels 9-14 %), and 16 % of those returns were taken for mixed pixels (a nearer neighbour
beam on another agent or the walker's other leg). What remained was soft: sigma(r) = 0.03 + 0.01
r is 0.30 m at 27 m (0.42 m for the pair; the simulator's range noise is 1.5 cm plus 1 cm
quantisation), so a beam that passed 0.6 m beyond a walker gave p_pass 0.76 and one that ended
at a static spot log-odds +0.05: far walkers and far clutter alike stayed at the prior. With
0.003 the pair's sigma at 27 m is 0.16 m; that alone made the short lags' "ended at it" on a
walker's own returns firm static evidence (pedestrian recall beyond 15 m 0.52 -> 0.47), so the
margin went from 0.3 to 0.2 m (a walker moves 0.2 m in 0.15 s). Per return, P > 0.6 (same
returns), old -> shipped: moving pedestrians 0.731 -> 0.755 (beyond 15 m 0.521 -> 0.557), cars
0.715 -> 0.729, bikes 0.902 -> 0.911; bushes 0.161 -> 0.153, poles 0.075 -> 0.057, parked cars
0.0005 -> 0.0001, trunks 0.0027 -> 0.0027, stopped agents 0.0081 -> 0.0070. Other pairs there:
0.003 / 0.3 m pedestrians 0.689, bushes 0.074; 0.003 / 0.15 m 0.782, bushes 0.201, stopped agents
0.019; 0.002 / 0.15 m 0.780, 0.187; 0.003 / 0.25 m 0.721, 0.108; 0.005 / 0.2 m 0.765, 0.170. Through
the tracker (input re-recorded with ``tests/tracking/pers_record.py``, ``replay_seeds.py`` tracker
seeds 0-3), old -> shipped: tuning logs (campus 12/77/31, crowded 5/12) MOTA 0.709 -> 0.723
(0.740/0.730/0.745/0.654/0.677 -> 0.747/0.736/0.759/0.670/0.705), IDF1 0.716 -> 0.723, misses
2512 -> 2357, false positives 291 -> 300, moving tracks ending persistent 0.814 -> 0.802 (more
tracks on far walkers, a smaller share of them confirmed), static clutter persistent 0.034 ->
0.027; validation (campus 53/44, crowded 41) 0.765 -> 0.777 (0.703/0.839/0.752 -> 0.734/0.854/
0.744), IDF1 0.725 -> 0.735, misses 2166 -> 2063, false positives 258 -> 288, moving persistent
0.824 -> 0.829, clutter 0.025 -> 0.026 (crowded 41 0.030 -> 0.049). 0.002 / 0.15 m on the tuning
logs: 0.727, IDF1 0.719, moving persistent 0.796 (the crowded logs 0.662 / 0.696 against 0.670 /
0.705). datmo bags (real SICK), tracker seeds 0-3, overtakes' red-car box RMS 0.166 / 0.162 /
0.219 / 0.183 -> 0.180 / 0.185 / 0.100 / 0.163 m (mean 0.183 -> 0.157), within 1 m 92-97 -> 96-99 %,
coverage 49-59 -> 57-63 %; the other bags unchanged within a point or two (seed 0). The figures
above are with the committed tracker (a8e0263); with the tracker of the 08:40 working tree (the
association's per-track ``centroid_noise`` on, helper DATMO) the same inputs gave tuning 0.715 ->
0.720 (campus 12 +0.015, crowded 12 +0.028, crowded 5 -0.010, campus 31 -0.007), IDF1 0.723 ->
0.724, moving persistent 0.802 -> 0.789, clutter 0.031 -> 0.029; validation 0.763 -> 0.779 (0.708 /
0.831 / 0.752 -> 0.728 / 0.860 / 0.749), IDF1 0.726 -> 0.731, moving persistent 0.827 -> 0.820,
clutter 0.026 -> 0.027; datmo overtakes (seeds 0-3) 0.139 / 0.150 / 0.072 / 0.153 -> 0.070 / 0.143 /
0.150 / 0.067 m (mean 0.129 -> 0.108), coverage 63-69 -> 63-71 %, intersection within 1 m 76 -> 91 %
(seed 0).
Not tried for want of time: keeping the free-space test's window from calling a spot occluded
when only a neighbour beam ended well before it and the centre beam passed (for far walkers 33-59
% of their "occluded" lags would pass, but trunks, mixed pixels and parked cars next to nearer
things were flagged 3-10x as often per return, ~0.3 % of building and parked-car returns). Tried in session 13 as ``occlusion_bracket``,
below.

Occlusion fallback (session 13, helper OCCL; ``occlusion_fallback_lags_s``, ``occlusion_bracket``,
both off by default). A return that every regular earlier scan saw occluded (wherever it saw the
spot, ``p_occl > 0.5``) has no evidence; with ``occlusion_fallback_lags_s`` (e.g. [0.6, 0.9]) the
youngest older buffered scan at those ages whose beam there was not occluded gives its free-space
evidence, as one regular scan would (passed: dynamic; ended at the spot: static, so scenery
behind a passer-by gets static evidence too; ``_fallback_kernel``, only the blind returns are
looked at; on the compiled paths only, i.e. one beam geometry, the receding test on and no
``max_parallax_rad``: elsewhere the options are ignored). A return with a neighbour beam more than
``mixed_pixel_jump_m`` nearer in the current scan (just behind an occlusion boundary,
``_beside_nearer``) gets no fallback: without that guard 92 % of the scenery it newly flagged on
crowded seed 5 were such returns (mixed pixels beside an edge, 524 of 637; moving returns 19 %).
``occlusion_bracket`` first tries the blind returns again on the regular scans, then on the older
ones, with the nearer of the two beams either side of the spot's fractional beam position (the
beams whose footprints overlap the spot's) instead of the 3-beam window, which is conservative at
occlusion boundaries. Why the gain is small: of the moving pedestrians' returns at 25-30 m
(crowded seed 5, the simulator's truth), 15 % are mixed-pixel candidates and 24 % blind, but the
scans 0.6 / 0.9 s old saw through only a quarter of the blind ones (5.7 % of the returns; on the
first 2000 scans, older scans up to 2 s with ``max_age_s`` 2: 3.1 % against 2.9 % at 0.6 / 0.75 /
0.9 s): the occluders stay (walkers of the same group, scenery beside the line of sight); they are
not passers-by. Per return (``tests/perception/motion_returns.py``, 120 s logs, within 30 m,
P > 0.6), crowded seed 5 / campus seed 12, off -> fallback [0.6, 0.9] unguarded -> guarded ->
guarded with the bracket: precision 0.942 / 0.958 -> 0.937 / 0.956 -> 0.941 / 0.957 -> 0.938 /
0.956, recall 0.784 / 0.774 -> 0.792 / 0.776 -> 0.790 / 0.776 -> 0.792 / 0.776; pedestrians 0.699
/ 0.774 -> 0.727 / 0.798 -> 0.722 / 0.791 -> 0.731 / 0.795, at 25-30 m 0.467 / 0.594 -> 0.501 /
0.604 -> 0.497 / 0.594 -> 0.513 / 0.594; (scan, moving agent) start proxy 0.815 / 0.777 -> 0.833 /
0.790 -> 0.830 / 0.785 -> 0.835 / 0.787; flagged: mixed pixels 0.047 / 0.018 -> 0.059 / 0.023 ->
0.048 / 0.019 -> 0.051 / 0.022, bushes 0.163 / 0.197 -> 0.168 / 0.201 -> 0.166 / 0.200 -> 0.173 /
0.206, walls 0.0079 / 0.0019 -> unchanged -> unchanged -> 0.0095 / 0.0019, parked cars, trunks,
buildings within 0.0001. The bracket unguarded (with the older scans): mixed pixels 0.077 / 0.036,
parked cars 0.0003 / 0.0001 (it also flags parked cars at 2-3 m: 105 returns on crowded 5).
Through the tracker (input recorded with ``tests/tracking/pers_record.py``, ``replay_seeds.py``
tracker seeds 0-3, baseline the session-12 recordings /tmp/WALK/c_m02; mean per log), off ->
fallback unguarded -> guarded -> guarded with the bracket (unguarded bracket: the last figure in
brackets): tuning (campus 12/77/31, crowded 5/12) MOTA 0.720 (0.755/0.738/0.741/0.653/0.714) ->
0.724 -> 0.724 (0.758/0.746/0.747/0.666/0.702) -> 0.726 (0.759/0.748/0.736/0.670/0.716) [0.728],
IDF1 0.724 -> 0.714 -> 0.725 -> 0.726 [0.723], misses 2430 -> 2319 -> 2361 -> 2315 [2243], false
positives 281 -> 347 -> 300 -> 319 [386], moving tracks ending persistent 0.789 -> 0.810 -> 0.811 ->
0.813 [0.791], static clutter persistent 0.029 -> 0.026 -> 0.025 -> 0.027 [0.027] (largest log
0.033 -> 0.032 -> 0.038 -> 0.044 [0.035]); validation (campus 53/44, crowded 41) MOTA 0.779
(0.728/0.860/0.749) -> 0.784 -> 0.786 (0.740/0.852/0.767) -> 0.792 (0.754/0.859/0.762) [0.786],
IDF1 0.731 -> 0.742 -> 0.744 -> 0.742 [0.738], misses 2067 -> 1992 -> 1954 -> 1940 [1889], false
positives 254 -> 269 -> 265 -> 256 [340], moving persistent 0.820 -> 0.811 -> 0.818 -> 0.806
[0.787], clutter 0.027 -> 0.022 -> 0.028 -> 0.019 [0.020]. Cost (the detector alone, crowded seed 5,
2000 scans, one process, alternating, best of 3, loaded machine): 0.186 -> 0.242 (guarded
fallback) -> 0.384 ms per scan (with the bracket). Left off: the MOTA gains (+0.004 / +0.007
guarded, +0.006 / +0.013 with the bracket) are about the size of the tracker seeds' noise on a
5-log mean, two of eight logs lose (crowded 12 and campus 44 guarded, campus 31 and campus 44
with the bracket), the issue's metric (moving tracks ending persistent) rises on the tuning logs
only, the detector costs 30 % (guarded) or 2x (bracket) more against a front end already over
its budget, and the real-laser datmo bags were not measured. With the options off, P(dynamic) is
unchanged bit for bit (the exactness tests pass with the defaults).

Far walkers' legs and the mixed-pixel rule (session 20, helper TRK10, issue 4; measured, not kept).
Of the tuning logs' ``no_track_static`` misses of single-return segments (campus 12 / crowded 5,
tracker seed 0: 971 rows, P(dynamic) 0.50 in most), 81 % / 52 % are mixed-pixel candidates: one
neighbour beam 0.3-0.8 m nearer (the walker's other leg), the other farther (the background), 4 %
/ 33 % have both neighbours farther. Exempting a candidate whose nearer neighbour is itself a lone
return (that neighbour's far side farther by more than ``mixed_pixel_jump_m`` too): per return
(``motion_returns.py``, within 30 m, P > 0.6), campus 12 / crowded 5 precision 0.958 / 0.942 ->
0.953 / 0.927, recall 0.774 / 0.784 -> 0.774 / 0.787, at 20-30 m 0.491 / 0.784 -> 0.493 / 0.793,
mixed pixels flagged 0.018 / 0.047 -> 0.036 / 0.082: the exempted far legs mostly get no dynamic
evidence either (the 3-beam window at 28 m is 0.7 m wide, more than a walker moves in 0.45 s, and
the window's nearest return is the walker's other leg), while real mixed pixels beside poles and
trunks get flagged. For the record, on the same returns: ``neighbour_beams`` 0 lifts 20-30 m recall
0.491 / 0.784 -> 0.583 / 0.842 but precision falls to 0.832 / 0.810 (bushes 0.20 -> 0.44, trunks
0.008 -> 0.17); ``mixed_pixel_jump_m`` 0 gives 0.536 / 0.833, precision 0.898 / 0.845.
Static evidence from the centre beam only (an experiment's monkeypatch, ``/tmp/TRK10/mr_centre.py``,
not code here): an earlier scan's "ended at the spot" counts only as far as its centre beam ended
there too; a neighbour beam of the 3-beam window ending there (a lateral walker's own earlier
return, 30 % of the never-persistent far walkers' updates carry static evidence) gives no evidence
instead. Per return, campus 12 / crowded 5: precision 0.958 / 0.942 -> 0.950 / 0.936, recall 0.774
/ 0.784 -> 0.792 / 0.792 (10-20 m 0.689 / 0.762 -> 0.733 / 0.774, 20-30 m 0.491 / 0.784 -> 0.504 /
0.791), (scan, agent) start proxy 0.777 / 0.815 -> 0.798 / 0.843, bushes 0.197 / 0.163 -> 0.221 /
0.187, stopped agents 0.019 / 0.025 -> 0.025 / 0.027. Through the tracker (tracker input recorded
with it, tuning logs, seeds 0-3): MOTA 0.725 -> 0.718, IDF1 0.729 -> 0.712, false positives 350 ->
461 a log, moving persistent 0.827 -> 0.839, static clutter 0.031 -> 0.042 (crowded 12 0.065):
the bushes' new flags become tracks. Not kept.

Beams without a measurement (session 24, helper NEG14, issue 4). A driver's error codes
(values below ``range_min``, NaN, -inf) are read as NaN (``records.LaserScan``), not as
no-returns: an earlier scan whose window at a spot holds such a beam gives that spot no
evidence (as if unseen), and in the current scan such a beam counts as not free for the
vacated test. On leg_tracker's ``negative_2.bag`` (a robot driving among no people, three
270 deg Hokuyos at 7.5 Hz, no pose) 5-6 % of the beams read codes of 6-15 mm, in runs of 1-6
beams at edges and on surfaces that return only part of the time (13-21 % read 0, the
driver's no-return, kept +inf: 93 % of those lie in open gaps, not inside a surface); read as +inf, a spot hit now where earlier scans read a code looked like
something appearing in free space (``p_no_return``), and chain pooling spread it over the
wall: a part of the "whole wall lines flagged in bursts" of session 23. Returns at
P > 0.6 (per scan, mean; the robot's own returns included) left / rear / right 16.0 / 12.2 /
15.7 -> 12.6 / 8.5 / 12.5 %; tracks (the tracker's, ``stream_log``) persistent 19 / 19 / 18 of
325 / 285 / 283 -> 8 / 5 / 9 of 250 / 239 / 225 (``trackstamp run``'s tables 17 / 18 / 14 ->
8 / 5 / 8; tracker ``random_state`` 1 / 2: 16 / 18 / 19 -> 10 / 7 / 8, 17 / 14 / 17 -> 8 / 6 / 11,
i.e. 5.0-6.9 -> 2.1-4.8 % over seeds 0-2, the right laser's 4.8 % the closest), issue 4's <= 5 %
met on each laser. Also measured: the references are always the
three previous scans there (ages 0.133 / 0.267 / 0.4 s for targets 0.15 / 0.3 / 0.45 s, stamps
0.128-0.139 s apart), and the flagged share has no period (autocorrelation 0.41 / 0.21 / 0.11
at lags 1-3 scans). Reading 0 as no measurement too (a first version, without the scan odometry's part): 4 / 3 / 8 of 145 / 126 / 129 (the right
laser over 5 %, and movers in front of open space would lose their no-return evidence); only
``pool_k`` 0 (codes as +inf): 10 / 12 / 10 of 320 / 281 / 285. On the still robot's
``demo_stationary_simple_environment.bag`` (0.7 % NaN beams) ``trackstamp run`` gives 92 -> 85
tracks, 10 -> 9 persistent, scans with a persistent track 93.6 -> 93.2 %. The simulator writes
none (its logs' P(dynamic) unchanged bit for bit), nor do datmo's bags but two_robots (33
readings below range_min). Cost: the scan kernel's extra pass over the beams when one did not
return, ~0.5 us a scan.
"""

from __future__ import annotations

import functools
import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.special import expit, logit, ndtr

from trackstamp.perception import special as _special
from trackstamp.records import LaserScan, Pose2D

__all__ = ["MotionDetector", "free_space_log_odds", "receding_log_odds", "vacated_gaps", "beam_lookup",
           "valid_returns", "segment_dynamic_score", "pool_chains", "window_ranges", "mixed_pixels", "beam_trig"]

log = logging.getLogger(__name__)
_TWO_PI = 2.0 * math.pi


@functools.lru_cache(maxsize=16)
def beam_trig(angle_min_rad: float, angle_increment_rad: float, n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) of the beam angles (n_beams,), read-only; cached, as a log keeps one geometry."""
    a = angle_min_rad + angle_increment_rad * np.arange(n_beams)
    c, s = np.cos(a), np.sin(a)
    c.flags.writeable = False
    s.flags.writeable = False
    return c, s


def _returned(r: np.ndarray) -> np.ndarray:
    """(n,) bool: the beam returned (finite, positive range)."""
    return np.isfinite(r) & (r > 0)


def _points_of(scan: LaserScan, idx: np.ndarray) -> np.ndarray:
    """(M, 2) laser-frame points of beams ``idx`` (same values as ``r * cos(angle)``...)."""
    c, s = beam_trig(float(scan.angle_min_rad), float(scan.angle_increment_rad), scan.n_beams)
    r = scan.ranges_m[idx]
    out = np.empty((idx.size, 2))
    np.multiply(r, c[idx], out=out[:, 0])
    np.multiply(r, s[idx], out=out[:, 1])
    return out


def valid_returns(scan: LaserScan) -> tuple[np.ndarray, np.ndarray]:
    """(points (M, 2) in the laser frame, beam indices (M,)) of the beams that returned.

    Non-finite and non-positive ranges count as no return (the reader already maps them to
    +inf; this keeps the detector safe on hand-made scans).
    """
    idx = np.flatnonzero(_returned(scan.ranges_m))
    return _points_of(scan, idx), idx


def _wrap(x: np.ndarray) -> np.ndarray:
    """``records.wrap_angle`` (same values): the modulo, the costly part, only when some
    angle is outside [-pi, pi) (with ``t = x + pi`` in [0, 2 pi), ``t % 2 pi`` is ``t``)."""
    t = np.asarray(x) + np.pi
    if t.size and t.min() >= 0.0 and t.max() < _TWO_PI:
        t -= np.pi
        return t
    return t % _TWO_PI - np.pi


def _is_full(n_beams, angle_increment_rad):
    inc = np.abs(angle_increment_rad)
    return n_beams * inc >= 2.0 * math.pi - 0.5 * inc


def _centre_beam(bearing_rad: np.ndarray, angle_min_rad, angle_increment_rad, n_beams) -> np.ndarray:
    """The beam nearest each bearing, unwrapped and unclipped (int64, same shape)."""
    inc = angle_increment_rad
    centre_angle = angle_min_rad + inc * 0.5 * (n_beams - 1)
    u = 0.5 * (n_beams - 1) + _wrap(bearing_rad - centre_angle) / inc
    return np.rint(u).astype(np.int64)


def beam_lookup(bearing_rad: np.ndarray, angle_min_rad: float, angle_increment_rad: float,
                n_beams: int, neighbour_beams: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Beams around each bearing: (centre in field (K,), window beams (K, W), window valid (K, W)).

    A scan covering the full circle wraps around; otherwise bearings outside the field are
    flagged and window beams off the field are invalid.
    """
    full = bool(_is_full(n_beams, angle_increment_rad))
    b = _centre_beam(bearing_rad, angle_min_rad, angle_increment_rad, n_beams)
    offsets = np.arange(-neighbour_beams, neighbour_beams + 1)
    win = b[:, None] + offsets[None, :]
    if full:
        return np.ones(b.shape, bool), np.mod(win, n_beams), np.ones(win.shape, bool)
    in_field = (b >= 0) & (b < n_beams)
    win_ok = (win >= 0) & (win < n_beams)
    return in_field, np.clip(win, 0, n_beams - 1), win_ok


def _sliding(values: np.ndarray, w: int, full: bool, pad, op) -> np.ndarray:
    """``op`` (np.minimum / np.logical_and) over each beam and its ``w`` neighbours on each
    side: wrapping around on a full circle, else with ``pad`` beyond the field's ends."""
    n = values.shape[0]
    if w == 0:
        return values.copy()
    if full:
        ext = values[np.arange(-w, n + w) % n]  # any w, even >= n
    else:
        ext = np.empty(n + 2 * w, dtype=values.dtype)
        ext[:w] = pad
        ext[w:w + n] = values
        ext[w + n:] = pad
    out = ext[:n].copy()
    for k in range(1, 2 * w + 1):
        op(out, ext[k:k + n], out=out)
    return out


@njit(cache=True, error_model="numpy")
def _scan_kernel(r, reach, w, full, jump, range_sigma_m, range_sigma_fraction):  # pragma: no cover - compiled
    """What the detector derives from one scan's ranges alone, in one pass (the values of the
    numpy helpers: minima and flags are exact): (returned (n,) ``_returned``; the window
    minimum of the ranges, no-returns at ``reach``, beams off the field at 0 (the current
    scan's, for ``vacated_gaps``); the same with no padding (``window_ranges``); all-no-return
    windows; the beam table's (2, n) values (``_beam_table``); mixed-pixel beams
    (``_mixed_beams``)). A beam without a measurement (NaN) counts as 0 in the first minimum
    (the spot cannot be said free now) and makes its windows' range NaN in the others (an
    earlier scan there gives no evidence), never a no-return."""
    n = r.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    rr = np.empty(n)
    n_ok = 0
    for b in range(n):
        ok[b] = math.isfinite(r[b]) and r[b] > 0
        rr[b] = r[b] if ok[b] else reach
        n_ok += ok[b]
    cur_min = np.empty(n)
    r_win = np.empty(n)
    nr_win = np.empty(n, dtype=np.bool_)
    values = np.empty((2, n))
    for b in range(n):
        lo = rr[b]
        lo0 = rr[b]
        none = not ok[b]
        for o in range(-w, w + 1):
            q = b + o
            if full:
                q = q % n
            elif q < 0 or q >= n:
                lo0 = 0.0 if lo0 > 0.0 else lo0  # off the field: the spot cannot be said free
                continue
            lo = min(lo, rr[q])
            lo0 = min(lo0, rr[q])
            none = none and not ok[q]
        cur_min[b] = lo0
        r_win[b] = lo
        nr_win[b] = none
        values[0, b] = lo
        values[1, b] = 0.0 if none else range_sigma_m + range_sigma_fraction * lo
    if n_ok < n:  # the windows holding a beam without a measurement (NaN): the spot cannot be said
        for q in range(n):  # free now (0), an earlier scan there gives no evidence (NaN, not all no-return)
            if r[q] == r[q]:
                continue
            for o in range(-w, w + 1):
                b = q + o
                if full:
                    b = b % n
                elif b < 0 or b >= n:
                    continue
                cur_min[b] = 0.0
                r_win[b] = np.nan
                nr_win[b] = False
                values[0, b] = np.nan
                values[1, b] = np.nan
    mixed = np.zeros(n, dtype=np.bool_)
    if jump > 0 and n >= 3:
        for b in range(1, n - 1):
            a = r[b - 1] if ok[b - 1] else np.inf
            c = r[b + 1] if ok[b + 1] else np.inf
            mid = r[b] if ok[b] else np.inf
            mixed[b] = mid > min(a, c) + jump and mid < max(a, c) - jump
    return ok, cur_min, r_win, nr_win, values, mixed


def _no_return_reach(scan: LaserScan, no_return_range_m: float) -> float:
    return scan.range_max_m if math.isfinite(scan.range_max_m) else no_return_range_m


def window_ranges(scan: LaserScan, neighbour_beams: int, no_return_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per beam of ``scan``: (the minimum range over it and its ``neighbour_beams`` neighbours
    on each side (n,), whether all of those are no-returns (n,)).

    No-returns count as the scan's ``range_max_m`` (``no_return_range_m`` if it is not
    finite); a window with a beam without a measurement (NaN) has range NaN (no evidence) and
    is not all no-return. A full-circle scan wraps around; elsewhere neighbours off the field
    are left out. Computed once per scan and reused for every later scan it is compared with.
    """
    r = scan.ranges_m
    if r.shape[0] == 0:
        return np.zeros(0), np.zeros(0, dtype=bool)
    no_ret = ~_returned(r)
    rr = np.where(no_ret, _no_return_reach(scan, no_return_range_m), r)
    unknown = np.isnan(r)
    if unknown.any():  # np.minimum carries the NaN over the window
        rr[unknown] = np.nan
        no_ret &= ~unknown
    full = bool(_is_full(r.shape[0], scan.angle_increment_rad))
    return (_sliding(rr, neighbour_beams, full, np.inf, np.minimum),
            _sliding(no_ret, neighbour_beams, full, True, np.logical_and))


@dataclass(frozen=True)
class _BeamTable:
    """Per beam of an earlier scan, what the forward test looks up: window range, its range
    noise (0 where the whole window is no-return), whether it is all no-return."""

    values: np.ndarray  # (2, n): window range, its range noise
    nr_win: np.ndarray  # (n,) bool


def _beam_table(windows: tuple[np.ndarray, np.ndarray], range_sigma_m: float,
                range_sigma_fraction: float) -> _BeamTable:
    r_win, nr_win = windows
    return _BeamTable(np.stack([r_win, np.where(nr_win, 0.0, range_sigma_m + range_sigma_fraction * r_win)]),
                      nr_win)


def _pose_tuple(p) -> tuple[float, float, float]:
    return (p.x_m, p.y_m, p.yaw_rad) if isinstance(p, Pose2D) else tuple(p)


def _pose_rows(poses) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(cos yaw, sin yaw, x, y), each (R,), of R poses (Pose2D records or (x, y, yaw) rows)."""
    pose = np.array([_pose_tuple(t) for t in poses], dtype=np.float64).reshape(-1, 3)
    return np.cos(pose[:, 2]), np.sin(pose[:, 2]), pose[:, 0], pose[:, 1]


def _inverse_pose(p) -> tuple[float, float, float]:
    """``Pose2D.inverse`` of a Pose2D or an (x, y, yaw) row, as a row (the same arithmetic,
    without building and validating a record)."""
    x, y, yaw = _pose_tuple(p)
    c, s = math.cos(yaw), math.sin(yaw)
    return (-c * x - s * y, s * x - c * y, -yaw)


def _compose_pose(a: tuple[float, float, float], b: Pose2D) -> tuple[float, float, float]:
    """``Pose2D.compose`` of row ``a`` with ``b``, as a row (same arithmetic; the yaw wrap of
    ``records.wrap_angle`` with Python floats, whose ``%`` is numpy's)."""
    x, y, yaw = a
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * b.x_m - s * b.y_m, y + s * b.x_m + c * b.y_m,
            (yaw + b.yaw_rad + math.pi) % _TWO_PI - math.pi)


def _forward_test(points_cur_laser_m: np.ndarray, prev_T_curs, prev_scans: list[LaserScan], *,
                  free_margin_m: float, range_sigma_m: float, range_sigma_fraction: float,
                  neighbour_beams: int, no_return_range_m: float,
                  windows: list[tuple[np.ndarray, np.ndarray]] | None = None,
                  tables: list[_BeamTable] | None = None, max_parallax_rad: float = 0.0):
    """For R earlier scans at once: (seen, p_pass, p_same, p_occl, all_no_return), each (R, N).

    All earlier scans are handled in one vectorised pass (their per-beam lookup tables, see
    ``window_ranges``, concatenated), so the cost per scan is a few numpy calls on R*N
    elements. ``windows`` / ``tables``: the earlier scans' ``window_ranges`` / beam tables, if
    already computed. Only the ``seen`` entries of the probabilities are meaningful.
    """
    if tables is None:
        if windows is None:
            windows = [window_ranges(sc, neighbour_beams, no_return_range_m) for sc in prev_scans]
        tables = [_beam_table(w, range_sigma_m, range_sigma_fraction) for w in windows]
    px, py = points_cur_laser_m[:, 0][None, :], points_cur_laser_m[:, 1][None, :]
    c, sn, tx, ty = (v[:, None] for v in _pose_rows(prev_T_curs))
    qx = c * px
    qx -= sn * py
    qx += tx
    qy = sn * px
    qy += c * py
    qy += ty
    rq = np.hypot(qx, qy)  # (R, N)
    bearing = np.arctan2(qy, qx)

    n_list = [sc.n_beams for sc in prev_scans]
    one_geometry = all(sc.n_beams == n_list[0] and sc.angle_min_rad == prev_scans[0].angle_min_rad
                       and sc.angle_increment_rad == prev_scans[0].angle_increment_rad for sc in prev_scans)
    if one_geometry:  # the usual case: scalars instead of (R, 1) columns
        sc0 = prev_scans[0]
        n_b, a0, inc = n_list[0], sc0.angle_min_rad, sc0.angle_increment_rad
        full = bool(_is_full(n_b, inc))
        b = _centre_beam(bearing, a0, inc, n_b)
        if full:
            in_field = np.ones(b.shape, bool)
            b = np.mod(b, n_b)
        else:
            bc = np.minimum(np.maximum(b, 0), n_b - 1)  # np.clip's wrapper costs more than the work
            in_field = bc == b
            b = bc
        if len(prev_scans) > 1:
            b += (n_b * np.arange(len(prev_scans)))[:, None]
    else:
        n_b = np.array(n_list)
        a0 = np.array([sc.angle_min_rad for sc in prev_scans])
        inc = np.array([sc.angle_increment_rad for sc in prev_scans])
        fl = _is_full(n_b, inc)[:, None]
        nn = n_b[:, None]
        b = _centre_beam(bearing, a0[:, None], inc[:, None], nn)
        in_field = fl | ((b >= 0) & (b < nn))
        offset = np.concatenate([[0], np.cumsum(n_b)[:-1]])
        b = offset[:, None] + np.where(fl, np.mod(b, nn), np.clip(b, 0, nn - 1))
    if len(tables) == 1:
        (r_prev, sig_p), all_no_return = tables[0].values[:, b], tables[0].nr_win[b]
    else:
        r_prev, sig_p = np.concatenate([t.values for t in tables], axis=1)[:, b]
        all_no_return = np.concatenate([t.nr_win for t in tables])[b]
    r_min = np.array([sc.range_min_m for sc in prev_scans])[:, None]
    seen = in_field & (rq >= r_min) & np.isfinite(r_prev)
    if max_parallax_rad > 0:  # the spot seen from too different a direction: no evidence
        cur_bearing = np.arctan2(py, px) + np.array([_pose_tuple(t)[2] for t in prev_T_curs])[:, None]
        seen &= np.abs(_wrap(bearing - cur_bearing)) <= max_parallax_rad

    d = r_prev - rq
    sig_q = range_sigma_m + range_sigma_fraction * rq
    sigma = np.sqrt(sig_q * sig_q + sig_p * sig_p)
    z = np.empty((2,) + d.shape)
    np.divide(d - free_margin_m, sigma, out=z[0])
    np.divide(-d - free_margin_m, sigma, out=z[1])
    p_pass, p_occl = ndtr(z)
    p_same = 1.0 - p_pass - p_occl
    np.maximum(p_same, 0.0, out=p_same)
    np.minimum(p_same, 1.0, out=p_same)
    return seen, p_pass, p_same, p_occl, all_no_return


@njit(cache=True, error_model="numpy")
def _range_and_beam(pose, r, x, y, centre_angle, inc, n_b):  # pragma: no cover - compiled
    """Point (x, y) mapped by pose row r ((cos, sin, tx, ty)): its range and its nearest beam
    (unwrapped, unclipped), as ``_pose_rows`` arithmetic, ``np.hypot`` and ``_centre_beam`` give."""
    c, sn = pose[r, 0], pose[r, 1]
    qx = c * x - sn * y + pose[r, 2]
    qy = sn * x + c * y + pose[r, 3]
    t = math.atan2(qy, qx) - centre_angle + math.pi  # _wrap: the modulo only off [0, 2 pi)
    if t < 0.0 or t >= 2.0 * math.pi:
        t = t % (2.0 * math.pi)
    return math.hypot(qx, qy), np.int64(np.rint(0.5 * (n_b - 1) + (t - math.pi) / inc))


_BEAM_MARGIN = 1e-9
"""The beam walk's margin (radians, as a share of the point's range): far above the rounding of
``_centre_beam``'s arithmetic (~1e-15 rad; beam units: < 1e-12), so a point found this far
inside a beam's wedge is given that beam by ``_centre_beam`` too."""


@functools.lru_cache(maxsize=16)
def beam_edges(angle_min_rad: float, angle_increment_rad: float, n_beams: int) -> np.ndarray:
    """(n_beams + 1, 2) unit vectors of the beam wedges' edges, edge k at ``angle_min_rad +
    (k - 0.5) * angle_increment_rad`` (beam k lies between edges k and k + 1), read-only; for
    ``_walk_beam``. Empty (0, 2) where the walk does not apply: a field not well inside the full
    circle (``_centre_beam`` wraps there), a decreasing or too coarse increment."""
    inc = angle_increment_rad
    if not (n_beams > 0 and 0.0 < inc < 0.5 * math.pi and n_beams * inc < 2.0 * math.pi - 1e-5):
        out = np.zeros((0, 2))
    else:
        a = angle_min_rad + (np.arange(n_beams + 1) - 0.5) * inc
        out = np.column_stack([np.cos(a), np.sin(a)])
    out.flags.writeable = False
    return out


@njit(cache=True, error_model="numpy")
def _walk_beam(qx, qy, edges, guess):  # pragma: no cover - compiled
    """The beam whose wedge holds the direction (qx, qy) by more than ``_BEAM_MARGIN``, found by
    walking from beam ``guess`` (consecutive returns fall on nearby beams) with two cross
    products a step instead of an ``atan2``; -1 when there is none within a few steps (a point
    off the field, behind the sensor, on a wedge's edge, a far jump; ``edges`` empty): the
    caller then takes ``_centre_beam``'s arithmetic. Where it returns a beam, that beam is
    ``_centre_beam``'s: the direction is inside its wedge, away from the edges by far more than
    the rounding of that arithmetic (``tests/perception/test_speedp_exact.py``)."""
    nb = edges.shape[0] - 1
    a = abs(qx) + abs(qy)
    if nb <= 0 or not (a > 0.0 and a < np.inf):
        return -1
    tol = _BEAM_MARGIN * a
    g = min(max(guess, 0), nb - 1)
    for _ in range(8):
        if edges[g, 0] * qy - edges[g, 1] * qx <= tol:  # not inside edge g: lower
            g -= 1
            if g < 0:
                return -1
        elif edges[g + 1, 0] * qy - edges[g + 1, 1] * qx >= -tol:  # not inside edge g + 1: higher
            g += 1
            if g >= nb:
                return -1
        else:
            return g
    return -1


@njit(cache=True, error_model="numpy")
def _mapped(pose, r, x, y):  # pragma: no cover - compiled
    """Point (x, y) mapped by pose row r ((cos, sin, tx, ty)), as ``_range_and_beam`` maps it."""
    c, sn = pose[r, 0], pose[r, 1]
    return c * x - sn * y + pose[r, 2], sn * x + c * y + pose[r, 3]


@njit(cache=True, error_model="numpy")
def _beam_of(qx, qy, centre_angle, inc, n_b):  # pragma: no cover - compiled
    """``_range_and_beam``'s beam of the mapped point (qx, qy) (unwrapped, unclipped)."""
    t = math.atan2(qy, qx) - centre_angle + math.pi
    if t < 0.0 or t >= 2.0 * math.pi:
        t = t % (2.0 * math.pi)
    return np.int64(np.rint(0.5 * (n_b - 1) + (t - math.pi) / inc))


NDTR_ONE_FROM = 10.0
"""scipy's ``ndtr`` is exactly 1.0 from here up (the complement 0.5 erfc(z / sqrt 2) < 2**-54 from
z ~ 8.29; ``tests/perception/test_speedo_exact.py`` sweeps it)."""
NDTR_ZERO_TO = -38.5
"""... and exactly 0.0 from here down (erfc underflows to 0 from z ~ -37.68)."""


@njit(cache=True, error_model="numpy")
def _ndtr_saturated(z):  # pragma: no cover - compiled
    """``_special.ndtr(z, 0)``, the same value, without the call where it is saturated (1.0 or
    0.0: about 40 % of the forward test's entries, a beam that passed metres beyond or ended
    metres before the spot; session 14)."""
    if z >= NDTR_ONE_FROM:
        return 1.0
    if z <= NDTR_ZERO_TO:
        return 0.0
    return _special.ndtr(z, 0)


@njit(cache=True, error_model="numpy")
def _forward_kernel(points, pose, margin, values, nr_win, r_min, a0, inc, n_b, full,
                    range_sigma_m, range_sigma_fraction, edges):  # pragma: no cover - compiled
    """``_forward_test`` for R earlier scans of one beam geometry, up to the normal CDF:
    (seen (R, N), z (2, R, N) the arguments of p_pass and p_occl, all_no_return (R, N)).
    ``pose`` (R, 4) rows (cos yaw, sin yaw, x, y) of prev_T_cur, ``margin`` (R,) the free
    margins, ``values`` (2, R * n_b) / ``nr_win`` (R * n_b,) the beam tables side by side.
    The operations of the numpy version in its order (the same values bit for bit)."""
    n_ref, n = pose.shape[0], points.shape[0]
    seen = np.empty((n_ref, n), dtype=np.bool_)
    anr = np.empty((n_ref, n), dtype=np.bool_)
    z = np.empty((2, n_ref, n))
    centre_angle = a0 + inc * 0.5 * (n_b - 1)
    for r in range(n_ref):
        guess = n_b // 2
        for i in range(n):
            if edges.shape[0]:  # the beam by the walk where it finds one (the same beam)
                qx, qy = _mapped(pose, r, points[i, 0], points[i, 1])
                b = _walk_beam(qx, qy, edges, guess)
                if b < 0:
                    b = _beam_of(qx, qy, centre_angle, inc, n_b)
                rq = math.hypot(qx, qy)
                guess = b
            else:
                rq, b = _range_and_beam(pose, r, points[i, 0], points[i, 1], centre_angle, inc, n_b)
            if full:
                b = b % n_b
                ok = True
            else:
                bc = min(max(b, 0), n_b - 1)
                ok = bc == b
                b = bc
            b += n_b * r
            r_prev = values[0, b]
            sig_p = values[1, b]
            anr[r, i] = nr_win[b]
            seen[r, i] = ok and rq >= r_min[r] and math.isfinite(r_prev)
            d = r_prev - rq
            sig_q = range_sigma_m + range_sigma_fraction * rq
            sigma = math.sqrt(sig_q * sig_q + sig_p * sig_p)
            z[0, r, i] = (d - margin[r]) / sigma
            z[1, r, i] = (-d - margin[r]) / sigma
    return seen, z, anr


@njit(cache=True, error_model="numpy")
def _free_space_kernel(seen, p, anr, lo_hit, lo_static, lo_no_return, prior):  # pragma: no cover - compiled
    """From the normal CDFs ``p`` (2, R, N) (p_pass, p_occl): p_same (R, N) and the prior's
    log-odds plus the free-space evidence summed over the earlier scans (N,), as
    ``_free_space_from_test`` and ``MotionDetector.update`` (same values bit for bit)."""
    n_ref, n = seen.shape
    p_same = np.empty((n_ref, n))
    total = np.empty(n)
    for i in range(n):
        acc = 0.0
        for r in range(n_ref):
            pp, po = p[0, r, i], p[1, r, i]
            ps = min(max(1.0 - pp - po, 0.0), 1.0)
            p_same[r, i] = ps
            if not seen[r, i]:
                lo = 0.0
            elif anr[r, i]:
                lo = pp * lo_no_return
            else:
                lo = pp * lo_hit + ps * lo_static
            acc = lo if r == 0 else acc + lo
        total[i] = prior + acc
    return p_same, total


@njit(cache=True, error_model="numpy")
def _beside_nearer(r, beams, jump):  # pragma: no cover - compiled
    """(N,) bool: the return on beam ``beams[i]`` of ranges ``r`` has a neighbour beam that
    returned more than ``jump`` nearer (it lies just behind an occlusion boundary of this scan,
    where mixed pixels are)."""
    n, nb = beams.shape[0], r.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        b = beams[i]
        lim = r[b] - jump
        for c in (b - 1, b + 1):
            if 0 <= c < nb and r[c] > 0 and r[c] < lim:
                out[i] = True
    return out


@njit(cache=True, error_model="numpy")
def _fallback_kernel(points, seen, p_occl, pose, margin, values, nr_win, r_min, bracket, skip, a0, inc, n_b, full,
                     range_sigma_m, range_sigma_fraction, lo_hit, lo_static, lo_no_return):  # pragma: no cover - compiled
    """Occlusion fallback (``occlusion_fallback_lags_s``): (N,) log-odds that the older scans
    give the returns every regular earlier scan saw occluded (``p_occl > 0.5`` wherever it saw
    the spot; ``seen``, ``p_occl`` (R, N) of the regular scans), 0 elsewhere. Per such return,
    the youngest older scan (``pose`` (F, 4) rows of prev_T_cur, youngest first; ``margin``,
    ``values``, ``nr_win``, ``r_min`` as ``_forward_kernel``) whose beam there was not occluded
    (it saw the spot, ``p_occl <= 0.5``) gives its free-space evidence, as one regular scan
    would; the others nothing. ``bracket`` (F,) bool: that scan's range at the spot is the nearer
    of the two beams whose footprints overlap the spot's (those either side of its fractional
    beam position; ``values`` / ``nr_win`` then hold the scan's per-beam ranges and noise,
    not the window tables). Returns with ``skip`` (``_beside_nearer``) get nothing. Normal CDF
    from ``math.erfc`` (the same value on both paths)."""
    n_ref, n = seen.shape
    n_fb = pose.shape[0]
    out = np.zeros(n)
    centre_angle = a0 + inc * 0.5 * (n_b - 1)
    rt2 = math.sqrt(2.0)
    for i in range(n):
        if skip[i]:
            continue
        blind = True
        for r in range(n_ref):
            if seen[r, i] and p_occl[r, i] <= 0.5:
                blind = False
                break
        if not blind:
            continue
        for f in range(n_fb):
            qx, qy = _mapped(pose, f, points[i, 0], points[i, 1])
            rq = math.hypot(qx, qy)
            t = math.atan2(qy, qx) - centre_angle + math.pi
            if t < 0.0 or t >= 2.0 * math.pi:
                t = t % (2.0 * math.pi)
            u = 0.5 * (n_b - 1) + (t - math.pi) / inc
            b = np.int64(np.rint(u))
            if bracket[f]:  # the nearer of the two beams either side of u
                b0 = np.int64(math.floor(u))
                b1 = b0 + 1
                if full:
                    b0, b1 = b0 % n_b, b1 % n_b
                elif b0 < 0 or b1 >= n_b:
                    continue
                b0 += n_b * f
                b1 += n_b * f
                b = b0 if values[0, b0] <= values[0, b1] else b1
            else:
                if full:
                    b = b % n_b
                elif b < 0 or b >= n_b:
                    continue
                b += n_b * f
            r_prev = values[0, b]
            if not (rq >= r_min[f] and math.isfinite(r_prev)):
                continue
            d = r_prev - rq
            sig_q = range_sigma_m + range_sigma_fraction * rq
            sigma = math.sqrt(sig_q * sig_q + values[1, b] * values[1, b])
            po = 0.5 * math.erfc(-((-d - margin[f]) / sigma) / rt2)
            if po > 0.5:
                continue
            pp = 0.5 * math.erfc(-((d - margin[f]) / sigma) / rt2)
            if nr_win[b]:
                out[i] = pp * lo_no_return
            else:
                out[i] = pp * lo_hit + min(max(1.0 - pp - po, 0.0), 1.0) * lo_static
            break
    return out


def _one_geometry(scans: list[LaserScan]) -> bool:
    """Whether the scans share one beam geometry (count, first angle, increment)."""
    s0 = scans[0]
    return all(sc.n_beams == s0.n_beams and sc.angle_min_rad == s0.angle_min_rad
               and sc.angle_increment_rad == s0.angle_increment_rad for sc in scans)


def _forward_evidence(points_cur_laser_m: np.ndarray, prev_T_curs, prev_scans: list[LaserScan],
                      free_margin_m: float | np.ndarray, tables: list[_BeamTable], range_sigma_m: float,
                      range_sigma_fraction: float, log_odds: tuple[float, float, float], prior: float):
    """``_forward_test`` and the summed free-space evidence (``_free_space_from_test``) of R
    earlier scans of one beam geometry, compiled (``_forward_kernel``, ``_free_space_kernel``)
    around one call of scipy's normal CDF: (the test's five (R, N) arrays, (N,) ``prior`` plus
    the evidence). The same values, bit for bit, as the numpy functions."""
    n_ref = len(prev_scans)
    c, sn, tx, ty = _pose_rows(prev_T_curs)
    pose = np.column_stack([c, sn, tx, ty])
    margin = np.broadcast_to(np.asarray(free_margin_m, dtype=np.float64).reshape(-1), (n_ref,)).copy()
    values = tables[0].values if n_ref == 1 else np.concatenate([t.values for t in tables], axis=1)
    nr_win = tables[0].nr_win if n_ref == 1 else np.concatenate([t.nr_win for t in tables])
    sc0 = prev_scans[0]
    r_min = np.array([sc.range_min_m for sc in prev_scans], dtype=np.float64)
    seen, z, anr = _forward_kernel(np.ascontiguousarray(points_cur_laser_m, dtype=np.float64), pose, margin,
                                   np.ascontiguousarray(values), np.ascontiguousarray(nr_win), r_min,
                                   float(sc0.angle_min_rad), float(sc0.angle_increment_rad), int(sc0.n_beams),
                                   bool(_is_full(sc0.n_beams, sc0.angle_increment_rad)),
                                   float(range_sigma_m), float(range_sigma_fraction), _NO_EDGES)
    p = ndtr(z)
    p_same, total = _free_space_kernel(seen, p, anr, float(log_odds[0]), float(log_odds[1]),
                                       float(log_odds[2]), float(prior))
    return (seen, p[0], p_same, p[1], anr), total


def _free_space_from_test(test, log_odds_hit: float, log_odds_static: float,
                          log_odds_no_return: float) -> np.ndarray:
    seen, p_pass, p_same, _, all_no_return = test
    lo = p_pass * log_odds_hit
    lo += p_same * log_odds_static
    np.copyto(lo, p_pass * log_odds_no_return, where=all_no_return)
    lo[~seen] = 0.0
    return lo


def free_space_log_odds(points_cur_laser_m: np.ndarray, prev_T_cur: Pose2D, prev_scan: LaserScan, *,
                        log_odds_hit: float, log_odds_static: float, log_odds_no_return: float,
                        free_margin_m: float, range_sigma_m: float, range_sigma_fraction: float,
                        neighbour_beams: int = 1, no_return_range_m: float = 30.0) -> np.ndarray:
    """(N,) log-odds of "dynamic" that one earlier scan gives each current return (0: no evidence).

    ``points_cur_laser_m`` (N, 2) in the current laser frame; ``prev_T_cur`` maps them into the
    earlier laser frame. See the module docstring for the model.
    """
    n = points_cur_laser_m.shape[0]
    if n == 0 or prev_scan.n_beams == 0:
        return np.zeros(n)
    test = _forward_test(points_cur_laser_m, [prev_T_cur], [prev_scan], free_margin_m=free_margin_m,
                         range_sigma_m=range_sigma_m, range_sigma_fraction=range_sigma_fraction,
                         neighbour_beams=neighbour_beams, no_return_range_m=no_return_range_m)
    return _free_space_from_test(test, log_odds_hit, log_odds_static, log_odds_no_return)[0]


def _current_window_min(scan: LaserScan, neighbour_beams: int, no_return_range_m: float) -> np.ndarray:
    """(n,) per beam of the current scan: the minimum range over it and its neighbours, no-returns
    counted at their reach, beams off the field and without a measurement (NaN) at 0 (there the
    spot cannot be said free)."""
    r = scan.ranges_m
    rr = np.where(_returned(r), r, np.where(np.isnan(r), 0.0, _no_return_reach(scan, no_return_range_m)))
    return _sliding(rr, neighbour_beams, bool(_is_full(r.shape[0], scan.angle_increment_rad)), 0.0, np.minimum)


@njit(cache=True, error_model="numpy")
def _vacated_kernel(pts, bounds, pose, a0, inc, nb, full, window_min, margin, w, cur_beams,
                    ranges, edges):  # pragma: no cover - compiled
    """``vacated_gaps`` with every earlier return allowed to count (``prev_front_ok`` all
    None): ``pts`` the R scans' returns one after another, scan r's at ``bounds[r]:bounds[r+1]``,
    ``pose`` (R, 4) rows (cos yaw, sin yaw, x, y) of cur_T_prev. The operations of the numpy
    version in its order (maxima are exact), so the same values bit for bit."""
    n_ref, n = pose.shape[0], cur_beams.shape[0]
    front = np.full((n_ref, nb), -np.inf)
    centre_angle = a0 + inc * 0.5 * (nb - 1)
    for r in range(n_ref):
        guess = nb // 2
        for k in range(bounds[r], bounds[r + 1]):
            if edges.shape[0]:  # the walk's beam (the same beam); the range only when it can count
                qx, qy = _mapped(pose, r, pts[k, 0], pts[k, 1])
                b = _walk_beam(qx, qy, edges, guess)
                if b < 0:
                    b = _beam_of(qx, qy, centre_angle, inc, nb)
                guess = b
                if full:
                    b = b % nb
                elif b < 0 or b >= nb:
                    continue
                # hypot and sqrt(x * x + y * y) differ by a few ulps: far from the test's edge,
                # the cheap one decides it (not vacated) as the exact one would
                s = math.sqrt(qx * qx + qy * qy)
                if window_min[b] <= (s + margin) * (1.0 - 1e-12):
                    continue
                r_e = math.hypot(qx, qy)
            else:
                r_e, b = _range_and_beam(pose, r, pts[k, 0], pts[k, 1], centre_angle, inc, nb)
                if full:
                    b = b % nb
                elif b < 0 or b >= nb:
                    continue
            if window_min[b] > r_e + margin and r_e > front[r, b]:
                front[r, b] = r_e
    out = np.empty((n_ref, n))
    for r in range(n_ref):
        for i in range(n):
            beam = cur_beams[i]
            f = -np.inf
            for o in range(-w, w + 1):  # the sliding maximum over the neighbour beams
                q = beam + o
                if full:
                    q = q % nb
                elif q < 0 or q >= nb:
                    continue
                f = max(f, front[r, q])
            rc = ranges[beam]
            out[r, i] = rc - f if (math.isfinite(f) and f < rc) else np.inf
    return out


def vacated_gaps(cur_scan: LaserScan, cur_beams: np.ndarray, prev_T_curs: list,
                 prev_points_laser_m: list[np.ndarray], prev_front_ok: list[np.ndarray | None], *,
                 free_margin_m: float, neighbour_beams: int = 1,
                 no_return_range_m: float = 30.0, cur_window_min_m: np.ndarray | None = None) -> np.ndarray:
    """(R, N) distance from each current return back to the nearest *vacated* return of each
    of R earlier scans in front of it on its beam (+inf when there is none).

    An earlier return is vacated when it lies inside the current field and every current beam
    around its bearing (``neighbour_beams`` on each side) now reaches more than
    ``free_margin_m`` beyond it: something stood there and has gone. ``cur_beams`` (N,) are the
    beam indices of the current returns; ``prev_T_curs[r]`` a Pose2D or an (x, y, yaw) row;
    ``prev_points_laser_m[r]`` (M_r, 2) the valid returns
    of earlier scan r in its own laser frame, ``prev_front_ok[r]`` (M_r,) which of them may
    count as vacated (None: all; mixed pixels may not: a lone point between two surfaces that
    the next beam passes looks vacated and would make the surface behind it recede). All R
    scans in one vectorised pass. ``cur_window_min_m``: ``_current_window_min`` of
    ``cur_scan``, if already computed.

    Each earlier return is looked up at its centre beam only (the window minimum of the current
    ranges there is precomputed per beam); the fronts are gathered per centre beam and then
    spread to the neighbours by a sliding maximum, which is the same as spreading every return.
    """
    n_ref = len(prev_T_curs)
    n = cur_beams.shape[0]
    nb = cur_scan.n_beams
    if n == 0 or n_ref == 0 or nb == 0:
        return np.full((n_ref, n), np.inf)
    sizes = [p.shape[0] for p in prev_points_laser_m]
    if sum(sizes) == 0:
        return np.full((n_ref, n), np.inf)
    if all(f is None for f in prev_front_ok):  # the detector's case: compiled, the same values
        if cur_window_min_m is None:
            cur_window_min_m = _current_window_min(cur_scan, neighbour_beams, no_return_range_m)
        c, sn, tx, ty = _pose_rows([_inverse_pose(p) for p in prev_T_curs])
        return _vacated_kernel(np.concatenate(prev_points_laser_m), np.cumsum([0, *sizes]),
                               np.column_stack([c, sn, tx, ty]), float(cur_scan.angle_min_rad),
                               float(cur_scan.angle_increment_rad), int(nb),
                               bool(_is_full(nb, cur_scan.angle_increment_rad)),
                               np.ascontiguousarray(cur_window_min_m, dtype=np.float64), float(free_margin_m),
                               int(neighbour_beams), np.ascontiguousarray(cur_beams, dtype=np.int64),
                               np.ascontiguousarray(cur_scan.ranges_m, dtype=np.float64), _NO_EDGES)
    ref_id = np.repeat(np.arange(n_ref), sizes)
    pts = np.concatenate(prev_points_laser_m)
    c, sn, tx, ty = (v[ref_id] for v in _pose_rows([_inverse_pose(p) for p in prev_T_curs]))
    ex = c * pts[:, 0] - sn * pts[:, 1] + tx
    ey = sn * pts[:, 0] + c * pts[:, 1] + ty
    r_e = np.hypot(ex, ey)
    full = bool(_is_full(nb, cur_scan.angle_increment_rad))
    b = _centre_beam(np.arctan2(ey, ex), cur_scan.angle_min_rad, cur_scan.angle_increment_rad, nb)
    if full:
        b = np.mod(b, nb)
        ok = None
    else:
        bc = np.minimum(np.maximum(b, 0), nb - 1)
        ok = bc == b
        b = bc
    if any(f is not None for f in prev_front_ok):
        front_ok = np.concatenate([np.ones(s, bool) if f is None else f
                                   for s, f in zip(sizes, prev_front_ok, strict=True)])
        ok = front_ok if ok is None else ok & front_ok
    if cur_window_min_m is None:
        cur_window_min_m = _current_window_min(cur_scan, neighbour_beams, no_return_range_m)
    vac = cur_window_min_m[b] > r_e + free_margin_m
    if ok is not None:
        vac &= ok
    vac = np.flatnonzero(vac)
    if vac.size == 0:
        return np.full((n_ref, n), np.inf)
    front = np.full(n_ref * nb, -np.inf)
    np.maximum.at(front, ref_id[vac] * nb + b[vac], r_e[vac])
    front = front.reshape(n_ref, nb)
    w = neighbour_beams
    if w:
        if full:
            ext = front[:, np.arange(-w, nb + w) % nb]
        else:
            ext = np.full((n_ref, nb + 2 * w), -np.inf)
            ext[:, w:w + nb] = front
        front = ext[:, :nb].copy()
        for k in range(1, 2 * w + 1):
            np.maximum(front, ext[:, k:k + nb], out=front)
    f = front[:, cur_beams]
    r_cur = cur_scan.ranges_m[cur_beams][None, :]
    return np.where(np.isfinite(f) & (f < r_cur), r_cur - f, np.inf)


def receding_log_odds(gaps_m: np.ndarray, lags_s: np.ndarray, seen: np.ndarray, p_occl: np.ndarray,
                      p_same: np.ndarray, *, log_odds_recede: float, max_object_speed_mps: float,
                      free_margin_m: float, recede_tolerance_m: float, recede_tolerance_fraction: float,
                      min_receding_scans: int = 2) -> np.ndarray:
    """(N,) log-odds of "dynamic" for returns of objects moving away from the sensor.

    ``gaps_m`` (R, N) from ``vacated_gaps``; ``lags_s`` (R,) the earlier scans' ages; ``seen``,
    ``p_occl``, ``p_same`` (R, N) from the free-space test. Earlier scan r *supports* a current
    return when the return is behind a vacated earlier return by more than the margin and at
    most ``max_object_speed_mps * lag_r`` (how far an object can have gone). A receding object
    leaves a trail: its earlier returns on the beam lie at ``r - v * lag_r``, one speed ``v``
    for every earlier scan. So the return is receding only when

    - at least ``min_receding_scans`` earlier scans support it;
    - their gaps fit ``gap_r = v * lag_r`` (``v`` the least-squares fit through the origin)
      within ``recede_tolerance_m + recede_tolerance_fraction * gap_r`` each: background
      revealed behind an object crossing the beams fails (the occluder's gap does not grow
      with the lag), as do vegetation and one-scan coincidences;
    - no earlier scan saw the spot occupied (``p_same > 0.5``) when the fitted motion says it
      should have been clear then (``v * lag_r > free_margin_m + recede_tolerance_m``; a slow
      walker may be seen at the same range by the most recent scan).

    Each supporting scan then gives ``p_occl * log_odds_recede``.
    """
    gaps_m = np.asarray(gaps_m, dtype=np.float64)
    return _receding_kernel(np.ascontiguousarray(gaps_m), np.ascontiguousarray(lags_s, dtype=np.float64).reshape(-1),
                            np.ascontiguousarray(seen, dtype=bool), np.ascontiguousarray(p_occl, dtype=np.float64),
                            np.ascontiguousarray(p_same, dtype=np.float64), float(log_odds_recede),
                            float(max_object_speed_mps), float(free_margin_m), float(recede_tolerance_m),
                            float(recede_tolerance_fraction), int(min_receding_scans))


@njit(cache=True, error_model="numpy")
def _receding_kernel(gaps, lags, seen, p_occl, p_same, lo_recede, v_max, margin, tol_m, tol_f,
                     min_scans):  # pragma: no cover - compiled
    """:func:`receding_log_odds` per return, the earlier scans summed in order (as numpy's
    reduction over the first axis), so the same values bit for bit."""
    n_ref, n = gaps.shape
    out = np.zeros(n)
    clear = margin + tol_m
    for i in range(n):
        n_sup = 0
        den = 0.0
        num = 0.0
        occl = 0.0
        for r in range(n_ref):
            gp = gaps[r, i]
            fin = math.isfinite(gp)
            if seen[r, i] and fin and gp > margin and gp <= v_max * lags[r]:
                n_sup += 1
                wr = lags[r]
                den += wr * wr
                num += wr * gp
                occl += p_occl[r, i]
        if n_sup < min_scans:
            continue
        v = num / den if den > 0 else 0.0
        ok = True
        for r in range(n_ref):
            gp = gaps[r, i]
            g = gp if math.isfinite(gp) else 0.0
            sup = seen[r, i] and math.isfinite(gp) and gp > margin and gp <= v_max * lags[r]
            if sup and not abs(g - v * lags[r]) <= tol_m + tol_f * g:
                ok = False
            if seen[r, i] and p_same[r, i] > 0.5 and v * lags[r] > clear:
                ok = False
        if ok:
            out[i] = occl * lo_recede
    return out




@njit(cache=True, error_model="numpy")
def _evidence_kernel(seen, p, anr, lo_hit, lo_static, lo_no_return, prior, past_pts, past_bounds, inv_pose,
                     a0, inc, nb, full, cur_window_min, margin, w, beams, ranges, lags, lo_recede, v_max,
                     tol_m, tol_f, min_scans, mixed_beam, pool_k, pool_gap2, pool_min_lo,
                     points, edges, extra):  # pragma: no cover - compiled
    """``MotionDetector.update`` after the normal CDF, in one call: the free-space sum
    (``_free_space_kernel``), the vacated gaps (``_vacated_kernel``), the receding test
    (``_receding_kernel``) added to the returns with a vacated front in at least
    ``min_scans`` earlier scans, mixed pixels back to the prior, chain pooling
    (``_pool_kernel``). The same kernels on the same values (the receding test is per return,
    so running it on every return and adding it to those only gives what the subset gave):
    the log-odds bit for bit. ``extra`` (N,) the occlusion fallback's log-odds, added after the
    free-space sum (empty: none)."""
    p_same, total = _free_space_kernel(seen, p, anr, lo_hit, lo_static, lo_no_return, prior)
    n_ref, n = seen.shape
    if extra.shape[0] == n:
        for i in range(n):
            total[i] += extra[i]
    if past_bounds[n_ref] > 0:
        gaps = _vacated_kernel(past_pts, past_bounds, inv_pose, a0, inc, nb, full, cur_window_min, margin, w,
                               beams, ranges, edges)
        rec = _receding_kernel(gaps, lags, seen, p[1], p_same, lo_recede, v_max, margin, tol_m, tol_f,
                               min_scans)
        for i in range(n):
            n_fin = 0
            for r in range(n_ref):
                n_fin += math.isfinite(gaps[r, i])
            if n_fin >= min_scans:
                total[i] += rec[i]
    for i in range(n):
        if mixed_beam[beams[i]]:
            total[i] = prior
    if pool_k > 0 and n >= pool_k:
        total = _pool_kernel(points, total, pool_k, pool_gap2, pool_min_lo)
    return total


@njit(cache=True, error_model="numpy")
def _update_kernel(r, reach, full, a0, inc, trig_c, trig_s, meta, cos_a, sin_a, values, nr_win, past_pts,
                   past_bounds, pa0, pinc, pnb, pfull, fp, ip, past_edges, cur_edges,
                   fb_pose, fb_margin, fb_values, fb_nr_win, fb_rmin, fb_bracket):  # pragma: no cover - compiled
    """``MotionDetector.update`` of one scan in one call (the fused path, see the module
    docstring): the per-scan tables (``_scan_kernel``), the returns' points (``_points_of``, from
    the cached beam trig ``trig_c``, ``trig_s``), and with R > 0 earlier scans the forward test
    (``_forward_kernel``), scipy's ``ndtr`` on the entries the earlier scan saw (the others are
    never read) and the rest (``_evidence_kernel``); with none, the mixed-pixel reset and
    pooling on the prior; then scipy's ``expit``. ``meta`` (R, 8) per earlier scan: prev_T_cur
    (x, y, yaw), its inverse (x, y, yaw), the scan's minimum range and its age; ``cos_a``,
    ``sin_a`` (2R,) numpy's cos / sin of the two yaws (R of prev_T_cur, then R of the
    inverses); ``values``, ``nr_win``, ``past_pts``, ``past_bounds`` the earlier scans' beam
    tables and returns side by side; ``fp``, ``ip`` the detector's parameters
    (``MotionDetector._kernel_params``); ``fb_*`` the occlusion fallback's older scans
    (``_fallback_kernel``; none: F = 0). The kernels and scipy functions of the step-by-step
    path on the same values, so P(dynamic) is the same bit for bit. Returns (P (N,), points
    (N, 2), beams (N,), window ranges, all-no-return windows, the beam table's values, the
    returns that may count as vacated)."""
    jump, sig_m, sig_f, lo_hit, lo_static, lo_nr, prior = fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6]
    lo_recede, v_max, tol_m, tol_f, pool_gap2, pool_min_lo = fp[7], fp[8], fp[9], fp[10], fp[11], fp[12]
    free_margin, margin_per_rad = fp[13], fp[14]
    w, min_scans, pool_k = ip[0], ip[1], ip[2]
    ok, cur_window_min, r_win, nr_win_cur, table_values, mixed_beam = _scan_kernel(
        r, reach, w, full, jump, sig_m, sig_f)
    nb = r.shape[0]
    n = 0
    for b in range(nb):
        n += ok[b]
    beams = np.empty(n, np.int64)
    points = np.empty((n, 2))
    n_kept = 0
    k = 0
    for b in range(nb):
        if ok[b]:
            beams[k] = b
            points[k, 0] = r[b] * trig_c[b]
            points[k, 1] = r[b] * trig_s[b]
            n_kept += not mixed_beam[b]
            k += 1
    kept = np.empty((n_kept, 2))
    k = 0
    for i in range(n):
        if not mixed_beam[beams[i]]:
            kept[k, 0], kept[k, 1] = points[i, 0], points[i, 1]
            k += 1
    n_ref = meta.shape[0]
    if n_ref > 0 and n > 0:
        pose = np.empty((n_ref, 4))
        inv = np.empty((n_ref, 4))
        margin = np.empty(n_ref)
        for q in range(n_ref):
            pose[q, 0], pose[q, 1], pose[q, 2], pose[q, 3] = cos_a[q], sin_a[q], meta[q, 0], meta[q, 1]
            inv[q, 0], inv[q, 1] = cos_a[n_ref + q], sin_a[n_ref + q]
            inv[q, 2], inv[q, 3] = meta[q, 3], meta[q, 4]
            margin[q] = free_margin if margin_per_rad == 0 else free_margin + margin_per_rad * abs(meta[q, 2])
        seen, z, anr = _forward_kernel(points, pose, margin, values, nr_win, meta[:, 6].copy(), pa0, pinc, pnb,
                                       pfull, sig_m, sig_f, past_edges)
        p = np.zeros((2, n_ref, n))
        for q in range(n_ref):
            for i in range(n):
                if seen[q, i]:
                    p[0, q, i] = _ndtr_saturated(z[0, q, i])
                    p[1, q, i] = _ndtr_saturated(z[1, q, i])
        if fb_pose.shape[0] > 0:
            extra = _fallback_kernel(points, seen, p[1], fb_pose, fb_margin, fb_values, fb_nr_win, fb_rmin, fb_bracket,
                                     _beside_nearer(r, beams, jump), pa0,
                                     pinc, pnb, pfull, sig_m, sig_f, lo_hit, lo_static, lo_nr)
        else:
            extra = np.zeros(0)
        total = _evidence_kernel(seen, p, anr, lo_hit, lo_static, lo_nr, prior, past_pts, past_bounds, inv, a0,
                                 inc, nb, full, cur_window_min, free_margin, w, beams, r, meta[:, 7].copy(),
                                 lo_recede, v_max, tol_m, tol_f, min_scans, mixed_beam, pool_k, pool_gap2,
                                 pool_min_lo, points, cur_edges, extra)
    else:
        total = np.full(n, prior)
        if pool_k > 0 and n >= pool_k:
            total = _pool_kernel(points, total, pool_k, pool_gap2, pool_min_lo)
    prob = np.empty(n)
    for i in range(n):
        prob[i] = _special.expit(total[i], 0)
    return prob, points, beams, r_win, nr_win_cur, table_values, kept


@njit(cache=True, error_model="numpy")
def _update3_kernel(r, reach, full, a0, inc, trig_c, trig_s, meta, cos_a, sin_a, v0, v1, v2, n0, n1, n2, q0, q1, q2,
                    pa0, pinc, pnb, pfull, fp, ip, past_edges, cur_edges,
                    fb_pose, fb_margin, fb_values, fb_nr_win, fb_rmin, fb_bracket):  # pragma: no cover - compiled
    """``_update_kernel`` with three earlier scans, their beam tables (``v*``, ``n*``) and returns
    (``q*``) given one by one: put side by side here (the values ``np.concatenate`` gives, and
    the bounds), then ``_update_kernel``."""
    nb0, nb1 = v0.shape[1], v1.shape[1]
    values = np.empty((2, nb0 + nb1 + v2.shape[1]))
    values[:, :nb0] = v0
    values[:, nb0:nb0 + nb1] = v1
    values[:, nb0 + nb1:] = v2
    nr_win = np.empty(values.shape[1], dtype=np.bool_)
    nr_win[:nb0] = n0
    nr_win[nb0:nb0 + nb1] = n1
    nr_win[nb0 + nb1:] = n2
    bounds = np.empty(4, np.int64)
    bounds[0] = 0
    bounds[1] = q0.shape[0]
    bounds[2] = bounds[1] + q1.shape[0]
    bounds[3] = bounds[2] + q2.shape[0]
    pts = np.empty((bounds[3], 2))
    pts[:bounds[1]] = q0
    pts[bounds[1]:bounds[2]] = q1
    pts[bounds[2]:] = q2
    return _update_kernel(r, reach, full, a0, inc, trig_c, trig_s, meta, cos_a, sin_a, values, nr_win, pts, bounds,
                          pa0, pinc, pnb, pfull, fp, ip, past_edges, cur_edges, fb_pose, fb_margin, fb_values,
                          fb_nr_win, fb_rmin, fb_bracket)


@njit(cache=True, error_model="numpy")
def _choose_references(stamps, stamp_s, half, max_age, targets):  # pragma: no cover - compiled
    """``MotionDetector._references`` on the buffered scans' stamps: per target age in order,
    the first buffered scan (the oldest among ties) of least ``|age - target|`` among those with
    ``half <= age <= max_age`` and ``age > 0``; each chosen once, in the order first chosen."""
    n = stamps.shape[0]
    ages = np.empty(n)
    cand = np.empty(n, np.int64)
    m = 0
    for j in range(n):
        a = stamp_s - stamps[j]
        ages[j] = a
        if a >= half and a > 0 and a <= max_age:
            cand[m] = j
            m += 1
    chosen = np.empty(targets.shape[0] if m else 0, np.int64)
    n_chosen = 0
    for t in range(chosen.shape[0]):
        best_j = cand[0]
        best = abs(ages[best_j] - targets[t])
        for u in range(1, m):
            d = abs(ages[cand[u]] - targets[t])
            if d < best:
                best_j, best = cand[u], d
        new = True
        for u in range(n_chosen):
            new = new and chosen[u] != best_j
        if new:
            chosen[n_chosen] = best_j
            n_chosen += 1
    return chosen[:n_chosen]


def _mixed_beams(r: np.ndarray, ok: np.ndarray, jump_m: float) -> np.ndarray:
    """(n,) bool per beam: mixed-pixel candidates (see ``mixed_pixels``); ``ok`` = ``_returned(r)``."""
    flag = np.zeros(r.size, dtype=bool)
    if jump_m <= 0 or r.size < 3:
        return flag
    rr = np.where(ok, r, np.inf)
    lo = np.minimum(rr[:-2], rr[2:])
    hi = np.maximum(rr[:-2], rr[2:])
    mid = rr[1:-1]
    flag[1:-1] = (mid > lo + jump_m) & (mid < hi - jump_m)
    return flag


def mixed_pixels(scan: LaserScan, jump_m: float) -> np.ndarray:
    """(M,) bool over the scan's valid returns (``valid_returns`` order): mixed-pixel candidates,
    i.e. returns more than ``jump_m`` beyond one neighbour beam's range and more than ``jump_m``
    before the other's (no-returns count as infinitely far; the first and last beams have
    one neighbour and are never flagged)."""
    r = scan.ranges_m
    ok = _returned(r)
    return _mixed_beams(r, ok, jump_m)[ok]


def pool_chains(points_m: np.ndarray, log_odds: np.ndarray, *, k: int, gap_m: float,
                min_log_odds: float) -> np.ndarray:
    """(N,) log-odds after pooling the evidence of rigid objects along the scan.

    ``points_m`` (N, 2) are a scan's returns in beam order, ``log_odds`` (N,) their log-odds of
    "dynamic". Consecutive returns closer than ``gap_m`` form a *chain* (the scan-order
    approximation of the 0.3 m single-linkage segment). When a chain's ``k``-th largest
    log-odds exceeds ``min_log_odds``, every return of the chain gets at least that value.

    Why: the free-space test sees motion only where a surface moves along its normal. The long
    side of a car driving past (or beside the ego at its speed) moves along itself: each of its
    returns lies where the earlier scans saw the same side, so it gets *static* evidence, and
    only the car's leading and trailing ends show the motion. One rigid object has one motion
    state, so ``k`` confidently dynamic returns on it make the whole chain dynamic. Requiring
    ``k`` of them (not one) keeps lone flagged returns on static things (a leaf, a range
    outlier) from spreading to the rest of the bush, wall or parked car.
    """
    n = log_odds.shape[0]
    if k <= 0 or n < k:
        return log_odds
    return _pool_kernel(np.ascontiguousarray(points_m, dtype=np.float64),
                        np.ascontiguousarray(log_odds, dtype=np.float64), int(k), float(gap_m * gap_m),
                        float(min_log_odds))


@njit(cache=True, error_model="numpy")
def _pool_kernel(points, log_odds, k, gap2, min_log_odds):  # pragma: no cover - compiled
    """:func:`pool_chains` in one pass per chain (consecutive returns with squared gap below
    ``gap2``): a chain with at least ``k`` log-odds above ``min_log_odds`` lifts its returns
    to its ``k``-th largest."""
    n = log_odds.shape[0]
    out = log_odds.copy()
    a = 0
    while a < n:
        e = a + 1
        while e < n:
            dx = points[e, 0] - points[e - 1, 0]
            dy = points[e, 1] - points[e - 1, 1]
            if dx * dx + dy * dy >= gap2:
                break
            e += 1
        n_conf = 0
        for i in range(a, e):
            n_conf += log_odds[i] > min_log_odds
        if n_conf >= k:
            kth = np.sort(log_odds[a:e])[e - a - k]
            for i in range(a, e):
                out[i] = max(log_odds[i], kth)
        a = e
    return out


def segment_dynamic_score(p_dynamic: np.ndarray, k: int = 3) -> float:
    """The k-th largest P(dynamic) of a segment's returns (its smallest when it has fewer)."""
    p = np.asarray(p_dynamic, dtype=np.float64).reshape(-1)
    if p.size == 0:
        return 0.0
    kk = min(k, p.size)
    return float(np.partition(p, p.size - kk)[p.size - kk])


@dataclass(frozen=True)
class _Past:
    scan: LaserScan
    odom_T_laser: Pose2D
    windows: tuple[np.ndarray, np.ndarray]
    points_laser_m: np.ndarray | None = None  # valid returns that may count as vacated (receding test only)
    front_ok: np.ndarray | None = None  # unused: points_laser_m holds only those (not mixed pixels)
    table: _BeamTable | None = None  # forward-test lookups per beam
    laser_T_odom: tuple[float, float, float] | None = None  # odom_T_laser inverted, (x, y, yaw)
    inv_cs: tuple[float, float] | None = None  # math.cos, math.sin of laser_T_odom's yaw (None: not kept)
    geometry: tuple[int, float, float] | None = None  # the scan's (n_beams, angle_min_rad, angle_increment_rad)


class MotionDetector:
    """Stateful motion detector: feed scans in time order, get P(dynamic) per valid return.

    ``update(scan, odom_T_laser)`` returns (N,) P(dynamic) for the scan's valid returns in beam
    order (``valid_returns``). Parameters as in the module docstring; probabilities are the
    inverse sensor model: ``p_hit`` = P(dynamic | an earlier beam passed through the spot),
    ``p_static`` = P(dynamic | an earlier beam ended at it), ``p_no_return`` = P(dynamic | an
    earlier no-return beam went past it), ``prior`` = P(dynamic) without evidence. After each
    update, ``last_points_laser_m`` (N, 2) and ``last_beam_indices`` (N,) are that scan's valid
    returns (the front end reuses them instead of projecting the scan again).
    """

    fused = True
    """Whether ``update`` takes the one-call compiled path when it applies (``_fused_update``;
    False: the step-by-step path, kept as the reference of the exactness tests)."""

    def __init__(self, n_previous_scans: int = 3, p_hit: float = 0.75, p_static: float = 0.4,
                 p_no_return: float = 0.6, prior: float = 0.5, free_margin_m: float = 0.3,
                 range_sigma_m: float = 0.03, range_sigma_fraction: float = 0.01,
                 scan_interval_s: float = 0.15, max_age_s: float = 1.0, neighbour_beams: int = 1,
                 no_return_range_m: float = 30.0, p_recede: float = 0.7,
                 max_object_speed_mps: float = 15.0, recede_tolerance_m: float = 0.1,
                 recede_tolerance_fraction: float = 0.05, min_receding_scans: int = 2,
                 mixed_pixel_jump_m: float = 0.3, pool_k: int = 3, pool_gap_m: float = 0.3,
                 pool_min_p: float = 0.7, long_lags_s: tuple[float, ...] = (), margin_per_rad_m: float = 0.5,
                 max_parallax_rad: float = 0.0, occlusion_fallback_lags_s: tuple[float, ...] = (),
                 occlusion_bracket: bool = False) -> None:
        if n_previous_scans < 1 or min_receding_scans < 1:
            raise ValueError("n_previous_scans and min_receding_scans must be >= 1")
        for name, p in (("p_hit", p_hit), ("p_static", p_static), ("p_no_return", p_no_return),
                        ("prior", prior), ("p_recede", p_recede), ("pool_min_p", pool_min_p)):
            if not 0.0 < p < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {p}")
        long_lags_s = tuple(float(v) for v in long_lags_s)
        if any(not 0 < v <= max_age_s for v in long_lags_s) or margin_per_rad_m < 0 or max_parallax_rad < 0:
            raise ValueError("long_lags_s must lie in (0, max_age_s]; margin_per_rad_m, max_parallax_rad >= 0")
        occlusion_fallback_lags_s = tuple(sorted(float(v) for v in occlusion_fallback_lags_s))
        if any(not 0 < v <= max_age_s for v in occlusion_fallback_lags_s):
            raise ValueError(f"occlusion_fallback_lags_s must lie in (0, max_age_s = {max_age_s}], "
                             f"got {list(occlusion_fallback_lags_s)}")
        if free_margin_m < 0 or range_sigma_m <= 0 or range_sigma_fraction < 0 or scan_interval_s < 0:
            raise ValueError("free_margin_m, range_sigma_fraction, scan_interval_s >= 0 and range_sigma_m > 0")
        self.n_previous_scans = n_previous_scans
        self.p_hit = p_hit
        self.p_static = p_static
        self.p_no_return = p_no_return
        self.prior = prior
        self.free_margin_m = free_margin_m
        self.range_sigma_m = range_sigma_m
        self.range_sigma_fraction = range_sigma_fraction
        self.scan_interval_s = scan_interval_s
        self.max_age_s = max_age_s
        self.neighbour_beams = neighbour_beams
        self.no_return_range_m = no_return_range_m
        self.p_recede = p_recede
        self.max_object_speed_mps = max_object_speed_mps
        self.recede_tolerance_m = recede_tolerance_m
        self.recede_tolerance_fraction = recede_tolerance_fraction
        self.min_receding_scans = min_receding_scans
        self.mixed_pixel_jump_m = mixed_pixel_jump_m
        self.pool_k = pool_k
        self.pool_gap_m = pool_gap_m
        self.pool_min_p = pool_min_p
        self.long_lags_s = long_lags_s
        self.margin_per_rad_m = margin_per_rad_m
        self.max_parallax_rad = max_parallax_rad
        self.occlusion_fallback_lags_s = occlusion_fallback_lags_s
        self.occlusion_bracket = bool(occlusion_bracket)
        self._fallback_targets_s = np.array(occlusion_fallback_lags_s, dtype=np.float64)
        self._buffer: deque[_Past] = deque()
        self._stamps: deque[float] = deque()  # the buffered scans' stamps, for ``_references``
        self._kernel_params = (
            np.array([mixed_pixel_jump_m, range_sigma_m, range_sigma_fraction, _logit(p_hit), _logit(p_static),
                      _logit(p_no_return), _logit(prior), _logit(p_recede), max_object_speed_mps, recede_tolerance_m,
                      recede_tolerance_fraction, pool_gap_m * pool_gap_m, _logit(pool_min_p), free_margin_m,
                      margin_per_rad_m], dtype=np.float64),
            np.array([neighbour_beams, min_receding_scans, pool_k], dtype=np.int64))
        """The parameters as ``_update_kernel`` reads them (``fp``, ``ip``), taken when the detector is made."""
        self._horizon_s = min(max_age_s, max((n_previous_scans + 0.5) * scan_interval_s,
                                             max(long_lags_s + occlusion_fallback_lags_s, default=0.0)
                                             + 0.5 * scan_interval_s))
        self._targets_s = np.array([k * scan_interval_s for k in range(1, n_previous_scans + 1)] + list(long_lags_s),
                                   dtype=np.float64)
        self.last_n_references = 0
        self._last_edges = None
        self.last_points_laser_m = np.zeros((0, 2))
        self.last_beam_indices = np.zeros(0, dtype=np.int64)

    @classmethod
    def from_config(cls, cfg) -> MotionDetector:
        """From a ``MotionConfig`` section."""
        skip = {"dynamic_threshold", "segment_score_k", "segment_dynamic_threshold"}
        return cls(**{k: v for k, v in cfg.model_dump().items() if k not in skip})

    def reset(self) -> None:
        self._buffer.clear()
        self._stamps.clear()

    def _references(self, stamp_s: float) -> list[_Past]:
        """Buffered scans nearest the target ages k * scan_interval_s, k = 1..n (ties: the older)."""
        buf = self._buffer
        if not buf:
            return []
        if len(self._stamps) != len(buf):  # the buffer was changed by hand
            self._stamps = deque(p.scan.stamp_s for p in buf)
        stamps = np.fromiter(self._stamps, dtype=np.float64, count=len(buf))
        chosen = _choose_references(stamps, float(stamp_s), 0.5 * self.scan_interval_s, float(self.max_age_s),
                                    self._targets_s)
        return [buf[j] for j in chosen.tolist()]

    def _fallback_refs(self, stamp_s: float, refs: list[_Past], sc0: LaserScan) -> list[_Past]:
        """The occlusion fallback's older scans: buffered scans nearest ``occlusion_fallback_lags_s``
        (youngest first), not among ``refs``, with the beam geometry of ``sc0``."""
        if not self.occlusion_fallback_lags_s or not self._buffer:
            return []
        buf = self._buffer
        stamps = np.fromiter(self._stamps, dtype=np.float64, count=len(buf))
        chosen = _choose_references(stamps, float(stamp_s), 0.5 * self.scan_interval_s, float(self.max_age_s),
                                    self._fallback_targets_s)
        ids = {id(p) for p in refs}
        out = []
        for j in chosen.tolist():
            sc = buf[j].scan
            if (id(buf[j]) not in ids and sc.n_beams == sc0.n_beams and sc.angle_min_rad == sc0.angle_min_rad
                    and sc.angle_increment_rad == sc0.angle_increment_rad):
                out.append(buf[j])
        return out

    def _fallback_list(self, stamp_s: float, refs: list[_Past], sc0: LaserScan) -> list[tuple[_Past, bool]]:
        """The occlusion fallback's scans in the order tried, with whether each is looked up by
        the bracketing beams: with ``occlusion_bracket`` the regular ones (youngest first), then
        the older ones (``occlusion_fallback_lags_s``) by the window, then by the bracket."""
        older = self._fallback_refs(stamp_s, refs, sc0)
        out = []
        if self.occlusion_bracket:
            out += [(p, True) for p in sorted(refs, key=lambda q: -q.scan.stamp_s)
                    if p.scan.n_beams == sc0.n_beams and p.scan.angle_min_rad == sc0.angle_min_rad
                    and p.scan.angle_increment_rad == sc0.angle_increment_rad]
        out += [(p, False) for p in older]
        if self.occlusion_bracket:
            out += [(p, True) for p in older]
        return out

    def _raw_table(self, past: _Past) -> _BeamTable:
        """Per beam of an earlier scan its own range (no-return: the reach) and range noise (0 for
        a no-return), whether it is a no-return: the bracket lookup's table."""
        r = past.scan.ranges_m
        no_ret = ~_returned(r) & ~np.isnan(r)  # no measurement (NaN): kept NaN, no evidence
        rr = np.where(no_ret, _no_return_reach(past.scan, self.no_return_range_m), r)
        return _BeamTable(np.stack([rr, np.where(no_ret, 0.0, self.range_sigma_m + self.range_sigma_fraction * rr)]),
                          no_ret)

    def _fallback_args(self, fb: list[tuple[_Past, bool]], odom_T_laser: Pose2D) -> tuple:
        """``_fallback_kernel``'s arguments (pose rows, margins, beam tables, minimum ranges,
        bracket flags) of the scans ``fb`` (``_fallback_list``); ``_NO_FALLBACK`` when there is none."""
        if not fb:
            return _NO_FALLBACK
        n_fb = len(fb)
        pose = np.empty((n_fb, 4))
        margin = np.empty(n_fb)
        r_min = np.empty(n_fb)
        bracket = np.empty(n_fb, dtype=np.bool_)
        tables = []
        for f, (p, br) in enumerate(fb):
            x, y, yaw = self._prev_T_cur(p, odom_T_laser)
            pose[f, 0], pose[f, 1], pose[f, 2], pose[f, 3] = math.cos(yaw), math.sin(yaw), x, y
            margin[f] = self.free_margin_m + self.margin_per_rad_m * abs(yaw)
            r_min[f] = p.scan.range_min_m
            bracket[f] = br
            tables.append(self._raw_table(p) if br else self._table(p))
        values = np.concatenate([t.values for t in tables], axis=1)
        nr_win = np.concatenate([t.nr_win for t in tables])
        return pose, margin, values, nr_win, r_min, bracket

    def update(self, scan: LaserScan, odom_T_laser: Pose2D) -> np.ndarray:
        """(N,) P(dynamic) of the scan's valid returns, in beam order; then remember the scan."""
        if self._buffer and scan.stamp_s < self._buffer[-1].scan.stamp_s:
            log.warning("scan stamp %.6f s before the previous one: motion history reset", scan.stamp_s)
            self.reset()
        if self.fused and _special.AVAILABLE and self.max_parallax_rad <= 0 and self.max_object_speed_mps > 0:
            prob = self._fused_update(scan, odom_T_laser)
            if prob is not None:
                return prob
        r = scan.ranges_m
        full = bool(_is_full(r.shape[0], scan.angle_increment_rad)) if r.shape[0] else False
        w = self.neighbour_beams
        ok, cur_window_min, r_win, nr_win, table_values, mixed_beam = _scan_kernel(
            np.ascontiguousarray(r), float(_no_return_reach(scan, self.no_return_range_m)), int(w), full,
            float(self.mixed_pixel_jump_m), float(self.range_sigma_m), float(self.range_sigma_fraction))
        beams = np.flatnonzero(ok)
        points = _points_of(scan, beams)
        self.last_points_laser_m, self.last_beam_indices = points, beams
        prior = _logit(self.prior)
        total = np.full(points.shape[0], prior)
        refs = self._references(scan.stamp_s)
        self.last_n_references = len(refs)
        refs = [p for p in refs if p.scan.n_beams > 0]
        if refs and points.shape[0]:
            prev_T_curs = [self._prev_T_cur(p, odom_T_laser) for p in refs]
            prev_scans = [p.scan for p in refs]
            margins = self._margins(prev_T_curs)
            tables = [self._table(p) for p in refs]
            log_odds = (_logit(self.p_hit), _logit(self.p_static), _logit(self.p_no_return))
            if (self.max_parallax_rad <= 0 and self.max_object_speed_mps > 0 and _one_geometry(prev_scans)
                    and all(p.front_ok is None for p in refs)):
                fb = self._fallback_list(scan.stamp_s, refs, prev_scans[0])
                kw = {"fallback": self._fallback_args(fb, odom_T_laser)} if fb else {}
                total = self._compiled_evidence(scan, beams, points, refs, prev_T_curs, margins, tables,
                                                log_odds, prior, cur_window_min, mixed_beam, **kw)
                self._remember(scan, odom_T_laser, points[~mixed_beam[beams]], (r_win, nr_win),
                               _BeamTable(table_values, nr_win))
                return expit(total)
            if self.max_parallax_rad <= 0 and _one_geometry(prev_scans):
                test, total = _forward_evidence(points, prev_T_curs, prev_scans, margins, tables,
                                                self.range_sigma_m, self.range_sigma_fraction, log_odds, prior)
            else:
                test = _forward_test(points, prev_T_curs, prev_scans, free_margin_m=margins,
                                     range_sigma_m=self.range_sigma_m, range_sigma_fraction=self.range_sigma_fraction,
                                     neighbour_beams=w, no_return_range_m=self.no_return_range_m,
                                     tables=tables, max_parallax_rad=self.max_parallax_rad)
                total += _free_space_from_test(test, *log_odds).sum(axis=0)
            lags = np.array([scan.stamp_s - p.scan.stamp_s for p in refs])
            if self.max_object_speed_mps > 0:
                gaps = vacated_gaps(scan, beams, prev_T_curs, [p.points_laser_m for p in refs],
                                    [p.front_ok for p in refs], free_margin_m=self.free_margin_m,
                                    neighbour_beams=w, no_return_range_m=self.no_return_range_m,
                                    cur_window_min_m=cur_window_min)
                # Only returns with a vacated front in enough earlier scans can be receding.
                cols = np.flatnonzero(np.isfinite(gaps).sum(axis=0) >= self.min_receding_scans)
                if cols.size:
                    seen, _, p_same, p_occl, _ = test
                    total[cols] += receding_log_odds(
                        gaps[:, cols], lags, seen[:, cols],
                        p_occl[:, cols], p_same[:, cols], log_odds_recede=_logit(self.p_recede),
                        max_object_speed_mps=self.max_object_speed_mps, free_margin_m=self.free_margin_m,
                        recede_tolerance_m=self.recede_tolerance_m,
                        recede_tolerance_fraction=self.recede_tolerance_fraction,
                        min_receding_scans=self.min_receding_scans)
        mixed = mixed_beam[beams]
        if points.shape[0]:
            total[mixed] = prior
            if self.pool_k > 0:
                total = pool_chains(points, total, k=self.pool_k, gap_m=self.pool_gap_m,
                                    min_log_odds=_logit(self.pool_min_p))
        self._remember(scan, odom_T_laser, points[~mixed], (r_win, nr_win), _BeamTable(table_values, nr_win))
        return expit(total)

    def _fused_update(self, scan: LaserScan, odom_T_laser: Pose2D) -> np.ndarray | None:
        """``update`` after the stamp check in one compiled call (``_update_kernel``): the same
        P(dynamic), points, beams and remembered scan, bit for bit, as the step-by-step path
        (``tests/perception/test_speedp_exact.py``). None (nothing changed) when an earlier scan
        needs that path (mixed beam geometries among them, an explicit ``front_ok``)."""
        refs = self._references(scan.stamp_s)
        n_refs = len(refs)
        stamp = scan.stamp_s
        bx, by, byaw = odom_T_laser.x_m, odom_T_laser.y_m, odom_T_laser.yaw_rad
        rows = []
        tables, past = [], []
        sc0 = None
        g0 = None
        for p in refs:
            sc = p.scan
            g = p.geometry or (sc.n_beams, sc.angle_min_rad, sc.angle_increment_rad)
            if g[0] == 0:
                continue
            if sc0 is None:
                sc0, g0 = sc, g
            elif g != g0:  # (n_beams, angle_min_rad, angle_increment_rad): finite, so == per field
                return None
            if p.front_ok is not None:
                return None
            # _prev_T_cur and _inverse_pose of it, written out (the same arithmetic; the inverse's
            # cos and sin kept with the scan, as it is compared with three later ones)
            inv, cs = p.laser_T_odom, p.inv_cs
            if inv is None:
                inv, cs = _inverse_pose(p.odom_T_laser), None
            ix, iy, iyaw = inv
            c, sn = cs if cs is not None else (math.cos(iyaw), math.sin(iyaw))
            x, y, yaw = ix + c * bx - sn * by, iy + sn * bx + c * by, (iyaw + byaw + math.pi) % _TWO_PI - math.pi
            c, sn = math.cos(yaw), math.sin(yaw)
            rows.append((x, y, yaw, -c * x - sn * y, sn * x - c * y, -yaw, sc.range_min_m, stamp - sc.stamp_s))
            tables.append(p.table if p.table is not None else self._table(p))
            past.append(p.points_laser_m)
        r = scan.ranges_m
        nb = r.shape[0]
        inc = float(scan.angle_increment_rad)
        full = nb * abs(inc) >= 2.0 * math.pi - 0.5 * abs(inc) if nb else False  # _is_full of floats
        trig_c, trig_s = beam_trig(float(scan.angle_min_rad), inc, nb)
        three = False
        if rows:
            meta = np.array(rows, dtype=np.float64)
            ang = np.array([q[2] for q in rows] + [q[5] for q in rows], dtype=np.float64)
            cos_a, sin_a = np.cos(ang), np.sin(ang)
            three = len(rows) == 3 and self.fused_three
            if three:  # the steady state: the tables are put side by side in the kernel (_update3_kernel)
                values = nr_win = pts = bounds = None
            elif len(rows) == 1:
                values, nr_win, pts = tables[0].values, tables[0].nr_win, past[0]
            else:
                values = np.concatenate([t.values for t in tables], axis=1)
                nr_win = np.concatenate([t.nr_win for t in tables])
                pts = np.concatenate(past)
            if not three:
                ends = [0]
                for q in past:
                    ends.append(ends[-1] + q.shape[0])
                bounds = np.array(ends, dtype=np.int64)
            pinc = float(sc0.angle_increment_rad)
            geometry = (float(sc0.angle_min_rad), pinc, sc0.n_beams,
                        sc0.n_beams * abs(pinc) >= 2.0 * math.pi - 0.5 * abs(pinc))
            edges = self._edges_of(geometry, (float(scan.angle_min_rad), inc, nb))
        else:
            meta, cos_a, sin_a, values, nr_win, pts, bounds = _NO_REFS
            geometry = (0.0, 1.0, 0, False)
            edges = (_NO_EDGES, _NO_EDGES)
        fallback = _NO_FALLBACK
        if rows and (self.occlusion_fallback_lags_s or self.occlusion_bracket):
            fallback = self._fallback_args(self._fallback_list(stamp, [p for p in refs if p.scan.n_beams > 0], sc0),
                                           odom_T_laser)
        fp, ip = self._kernel_params
        reach = float(_no_return_reach(scan, self.no_return_range_m))
        if three:
            t0, t1, t2 = tables
            prob, points, beams, r_win, nr_win_cur, table_values, kept = _update3_kernel(
                r, reach, full, float(scan.angle_min_rad), inc, trig_c, trig_s, meta, cos_a, sin_a, t0.values,
                t1.values, t2.values, t0.nr_win, t1.nr_win, t2.nr_win, past[0], past[1], past[2], *geometry, fp, ip,
                *edges, *fallback)
        else:
            prob, points, beams, r_win, nr_win_cur, table_values, kept = _update_kernel(
                r, reach, full, float(scan.angle_min_rad), inc, trig_c, trig_s, meta, cos_a, sin_a, values, nr_win,
                pts, bounds, *geometry, fp, ip, *edges, *fallback)
        self.last_n_references = n_refs
        self.last_points_laser_m, self.last_beam_indices = points, beams
        table = object.__new__(_BeamTable)  # _BeamTable(table_values, nr_win_cur) without its frozen __init__
        table.__dict__.update(values=table_values, nr_win=nr_win_cur)
        self._remember(scan, odom_T_laser, kept, (r_win, nr_win_cur), table)
        return prob

    fused_three = True
    """With three earlier scans (the steady state), their tables are put side by side inside the
    kernel (``_update3_kernel``) instead of by three ``np.concatenate`` calls (False: those)."""

    def _edges_of(self, geometry: tuple, current: tuple) -> tuple[np.ndarray, np.ndarray]:
        """``(beam_edges(*geometry[:3]), beam_edges(*current))``, the last pair kept (a log has one
        beam geometry: two cached look-ups a scan fewer)."""
        key = (geometry[:3], current)
        last = self._last_edges
        if last is None or last[0] != key:
            last = self._last_edges = (key, (beam_edges(*geometry[:3]), beam_edges(*current)))
        return last[1]

    def _compiled_evidence(self, scan: LaserScan, beams: np.ndarray, points: np.ndarray, refs: list[_Past],
                           prev_T_curs: list, margins, tables: list[_BeamTable], log_odds, prior: float,
                           cur_window_min: np.ndarray, mixed_beam: np.ndarray, fallback=None) -> np.ndarray:
        """(N,) log-odds of the scan's returns (before ``expit``) with the receding test on and
        one beam geometry: the forward test (``_forward_kernel``), scipy's ``ndtr``, then the
        rest of ``update`` in one compiled call (``_evidence_kernel``). The same values, bit
        for bit, as the step-by-step path (``tests/perception/test_speed_exact.py``). ``fallback``:
        the occlusion fallback's arguments (``_fallback_args``), None: off."""
        n_ref = len(refs)
        sc0 = refs[0].scan
        c, sn, tx, ty = _pose_rows(prev_T_curs)
        pose = np.empty((n_ref, 4))
        pose[:, 0], pose[:, 1], pose[:, 2], pose[:, 3] = c, sn, tx, ty
        margin = np.empty(n_ref)
        margin[:] = np.asarray(margins, dtype=np.float64).reshape(-1)
        if n_ref == 1:
            values, nr_win = tables[0].values, tables[0].nr_win
        else:
            values = np.concatenate([t.values for t in tables], axis=1)
            nr_win = np.concatenate([t.nr_win for t in tables])
        r_min = np.array([p.scan.range_min_m for p in refs], dtype=np.float64)
        seen, z, anr = _forward_kernel(points, pose, margin, values, nr_win, r_min,
                                       float(sc0.angle_min_rad), float(sc0.angle_increment_rad), int(sc0.n_beams),
                                       bool(_is_full(sc0.n_beams, sc0.angle_increment_rad)),
                                       float(self.range_sigma_m), float(self.range_sigma_fraction), _NO_EDGES)
        p = ndtr(z)
        extra = _NO_EXTRA
        if fallback is not None:
            skip = _beside_nearer(np.ascontiguousarray(scan.ranges_m, dtype=np.float64), beams,
                                  float(self.mixed_pixel_jump_m))
            extra = _fallback_kernel(points, seen, p[1], *fallback, skip, float(sc0.angle_min_rad),
                                     float(sc0.angle_increment_rad), int(sc0.n_beams),
                                     bool(_is_full(sc0.n_beams, sc0.angle_increment_rad)), float(self.range_sigma_m),
                                     float(self.range_sigma_fraction), float(log_odds[0]), float(log_odds[1]),
                                     float(log_odds[2]))
        past = [r.points_laser_m for r in refs]
        sizes = [q.shape[0] for q in past]
        c, sn, tx, ty = _pose_rows([_inverse_pose(t) for t in prev_T_curs])
        inv = np.empty((n_ref, 4))
        inv[:, 0], inv[:, 1], inv[:, 2], inv[:, 3] = c, sn, tx, ty
        nb = scan.n_beams
        lags = np.array([scan.stamp_s - r.scan.stamp_s for r in refs])
        return _evidence_kernel(
            seen, p, anr, float(log_odds[0]), float(log_odds[1]), float(log_odds[2]), float(prior),
            np.concatenate(past) if n_ref > 1 else past[0], np.cumsum([0, *sizes]), inv,
            float(scan.angle_min_rad), float(scan.angle_increment_rad), int(nb),
            bool(_is_full(nb, scan.angle_increment_rad)), cur_window_min, float(self.free_margin_m),
            int(self.neighbour_beams), beams, np.ascontiguousarray(scan.ranges_m, dtype=np.float64), lags,
            float(_logit(self.p_recede)), float(self.max_object_speed_mps), float(self.recede_tolerance_m),
            float(self.recede_tolerance_fraction), int(self.min_receding_scans), mixed_beam,
            int(self.pool_k), float(self.pool_gap_m * self.pool_gap_m), float(_logit(self.pool_min_p)), points,
            _NO_EDGES, extra)

    def _margins(self, prev_T_curs) -> float | np.ndarray:
        """The free margin per earlier scan, (R, 1), or a float when it is the same for all:
        ``free_margin_m`` plus ``margin_per_rad_m`` per radian the ego turned since that scan."""
        if self.margin_per_rad_m == 0:
            return self.free_margin_m
        yaw = np.array([_pose_tuple(t)[2] for t in prev_T_curs], dtype=np.float64)
        return (self.free_margin_m + self.margin_per_rad_m * np.abs(yaw))[:, None]

    def _table(self, past: _Past) -> _BeamTable:
        return past.table if past.table is not None else _beam_table(past.windows, self.range_sigma_m,
                                                                     self.range_sigma_fraction)

    @staticmethod
    def _prev_T_cur(past: _Past, odom_T_laser: Pose2D) -> tuple[float, float, float]:
        """``past.odom_T_laser.inverse().compose(odom_T_laser)`` as an (x, y, yaw) row."""
        inv = past.laser_T_odom if past.laser_T_odom is not None else _inverse_pose(past.odom_T_laser)
        return _compose_pose(inv, odom_T_laser)

    def forget_last(self) -> None:
        """Forget the last scan ``update`` remembered, so that it can be given again with a better
        pose (the front end's scan odometry: P(dynamic) of a scan from its registered pose)."""
        if self._buffer:
            self._buffer.pop()
            if len(self._stamps) > len(self._buffer):
                self._stamps.pop()

    def set_last_pose(self, odom_T_laser: Pose2D) -> None:
        """Replace the pose of the last scan (when ego-motion refines its predicted pose)."""
        if self._buffer:
            last = self._buffer[-1]
            self._buffer[-1] = _Past(last.scan, odom_T_laser, last.windows, last.points_laser_m, last.front_ok,
                                     last.table, _inverse_pose(odom_T_laser))

    def _remember(self, scan: LaserScan, odom_T_laser: Pose2D, points_laser_m: np.ndarray,
                  windows: tuple[np.ndarray, np.ndarray], table: _BeamTable | None = None) -> None:
        if table is None:
            table = _beam_table(windows, self.range_sigma_m, self.range_sigma_fraction)
        inv = _inverse_pose(odom_T_laser)
        past = object.__new__(_Past)  # _Past(...) without its frozen __init__ (nothing to check)
        past.__dict__.update(scan=scan, odom_T_laser=odom_T_laser, windows=windows, points_laser_m=points_laser_m,
                             front_ok=None, table=table, laser_T_odom=inv, inv_cs=(math.cos(inv[2]), math.sin(inv[2])),
                             geometry=(scan.n_beams, scan.angle_min_rad, scan.angle_increment_rad))
        self._buffer.append(past)
        self._stamps.append(scan.stamp_s)
        horizon = self._horizon_s
        while (len(self._buffer) > self.n_previous_scans + 1
               and scan.stamp_s - self._buffer[0].scan.stamp_s > horizon):
            self._buffer.popleft()
            self._stamps.popleft()


_NO_REFS = (np.zeros((0, 8)), np.zeros(0), np.zeros(0), np.zeros((2, 0)), np.zeros(0, dtype=np.bool_),
            np.zeros((0, 2)), np.zeros(1, dtype=np.int64))
"""``_update_kernel``'s earlier-scan arguments when there is none (never written)."""
_NO_EDGES = np.zeros((0, 2))
_NO_EDGES.flags.writeable = False
_NO_EXTRA = np.zeros(0)
_NO_EXTRA.flags.writeable = False
_NO_FALLBACK = (np.zeros((0, 4)), np.zeros(0), np.zeros((2, 0)), np.zeros(0, dtype=np.bool_), np.zeros(0),
                np.zeros(0, dtype=np.bool_))
"""``_update_kernel``'s occlusion-fallback arguments when it is off (never read)."""


@functools.lru_cache(maxsize=64)
def _logit(p: float) -> float:
    return float(logit(p))
