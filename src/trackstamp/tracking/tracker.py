"""Multi-target tracker: sample-based JPDA over segments, with HMM persistency (paper §4.1.2).

Stone Soup style: the motion model, associator, initiator, deleter and persistency filter are
collaborators handed to :class:`Tracker`; :meth:`Tracker.from_config` builds the defaults.
The collaborators and the per-scan measurements have their modules: ``motion_model``,
``association``, ``initiator``, ``deleter``, ``persistency``, ``chains`` and ``measurements``.
All tracks' particles live in one (T, P, 5) array in the fixed odom frame, so prediction,
association and the HMM update run once per scan for every track together.

Per scan (``step``):

1. tracks unobserved for more than ``max_missed_s`` are dropped *before* anything else, so
   after a time gap tracks coast and are dropped, never jump onto far-away segments; with
   ``revive_s > 0`` an established (once persistent) one is *lost* instead, for ``revive_s``
   more: it takes no part in association, deletion rules (b)-(e) or the initiator's
   exclusions, and a segment that would start a new track within its revival gate revives it
   (:meth:`Tracker._revive`: a walker back from behind an occluder keeps its id and verdict);
2. every particle is predicted to the scan's stamp (a repeated stamp predicts nothing);
3. neighbouring segments are merged into measurements (:func:`group_segments`); with
   ``split_margin_m > 0`` a measurement that two or more tracks claim is split among them
   (:func:`split_claimed`); with ``peel_m > 0`` instead :func:`peel_claimed` also peels off the
   returns of a measurement too far from the pedestrian-sized track that claims it (a second
   walker abreast), as a measurement of its own that may start a track; their
   centroids (base_link) are mapped into odom with ``odom_T_base`` and associated
   (:class:`~trackstamp.tracking.association.SampleJPDA`);
4. a track is *updated* by its most probable segment j* = argmax_j beta_tj when
   beta_tj* >= ``assoc_min_beta``; it then emits a :class:`~trackstamp.records.TrackObservation`
   (with ``withhold_ratio > 0`` not while it has been updated by small static fragments of its
   extent for ``withhold_after_s``: :func:`withheld_fragments`; the track is updated all the same);
5. the HMM observation of every live track is Y_k = Redetected when it was updated by a
   *dynamic* segment (mean P(dynamic) >= ``redetect_p_dynamic``, or its ``redetect_kth``-th
   largest P(dynamic) >= ``redetect_kth_p_dynamic``: a car's long sides, moving along
   themselves, get static evidence and drag the mean down) *and* the track's estimated speed (norm of
   its particles' mean velocity, after this scan's update) is at least
   ``redetect_min_speed_mps``; NonRedetected otherwise (not updated, updated by a
   static-looking segment, or a track that does not move). Why the speed: the motion
   detector's false alarms on static things (thin poles beside dropouts, mixed pixels, range
   noise at 30+ m) repeat at random scans on the same spot, and a track on such a spot keeps a
   mean velocity near 0, whereas "persistent" means "a moving object"; a tracked thing that
   stops is NonRedetected, as its truth says. With ``redetect_displacement_m > 0`` an updated
   track is also Redetected when the updating segment's centroid lies at least that far from
   the track's centroid recorded ``redetect_window_s`` earlier and that earlier place is seen
   empty now (:func:`vacated`: no return near it, none in front of it): the motion detector's
   free-space test cannot see an object walking straight away from the laser, its returns fall
   where it stood a moment ago, and such a pedestrian is flagged in about half the scans, fewer
   than the > 61 % the paper's B needs. B and the HMM are unchanged, only the observation is
   completed. With ``chain_redetect_all`` (the shipped default) every track keeps a
   :class:`MotionChains` chain of the measurements that update it, and an update is also
   Redetected when that chain has moved steadily along a line over the chain window, its old
   place seen empty (a walker heading away from the laser; clutter jitters in place). The deleter's ``min_age_s`` keeps a never-persistent track that long before
   rule (b) can drop it, so that this evidence has time to come. With ``chain_speed_min_span_s > 0``
   the speed this step and the deleter read is the larger of the particles' and the chain's line
   speed (:meth:`MotionChains.line_speed`: a sparse far walker's particle speed dips under the
   gates while its centroids walk on). The forward filter advances all tracks at once;
6. the deleter drops tracks (see :class:`PersistencyDeleter`; speeds as in step 5);
7. new tracks start from segments with mean P(dynamic) >= ``min_p_dynamic`` (with
   ``init_rule_dynamic`` also those step 5's rule calls dynamic) and at least
   ``min_points`` returns that no track explains (sum_t beta_tj < ``explained_beta`` and no
   track mean within ``exclusion_m``, or with the initiator's ``centre_exclusion_m`` the
   centroid rule of :meth:`DynamicSegmentInitiator.select`); their first HMM observation is
   Redetected. With ``centre_inherit`` (off by default; measured with the centre rule at 0.4 m and
   ``explained_beta`` 0.3) a track the centre rule starts beside a small track updated that scan (a
   second walker abreast, on its own measurement) is that walker's heir, as a cut run's track is
   (:meth:`Tracker._settle_heirs`, ``pair_grace_s``); the figures are in the config's description.
   Session 18 (all off, measured in ``centre_heir_min_age_s``'s description): the centre rule
   only abreast of a moving small track (the initiator's ``centre_max_cos``: a bike seen end-on
   is small, its fragments lie along its way), no verdict for an heir when it or its parent was
   ever faster than ``peel_max_speed_mps`` (``centre_heir_walkers``), and a later settling age
   (``centre_heir_min_age_s``).
8. with a ``backfill`` (``tracking/backfill.py``, ``TrackerConfig.backfill_s``) the step's
   measurements and their owners are kept for a while, and a track 0.6 s old gets the ones no track
   took along the line of its first updates in the 2 s before its birth (``last_backfilled``); the
   filter, the HMM and the verdicts never see them.
9. with a ``handover`` (``tracking/handover.py``, ``TrackerConfig.handover_s``) a persistent track that
   ends is kept for a while, and a track that becomes established later and was born where that one's
   fitted velocity puts it is its continuation (``handovers``: new id -> old id; nothing else
   changes, the observations and verdicts are the same: the front end does not use it yet).

Compiled (session 9): a step is a handful of compiled calls, one per phase: the measurements'
values (``_scan_stats_kernel``), the association (``association._associate_kernel``), the best
segments with the tracks' means (``_best_segments_kernel``), the HMM step with its bookkeeping
(``_hmm_step_kernel``), the deleter's rules (``_rules_kernel``) and the initiator's shipped rules
(``_select_kernel``); the random draws stay numpy calls in their order. Each phase's previous code
is kept as a ``*_reference`` method (``Tracker._compiled = False``), equal bit for bit
(``tests/tracking/test_speedt_exact.py``; the replays of campus 12/31 and crowded 5, tracker seeds
0/1, give identical observation and track tables). Measured replaying the recorded tracker input
(the session-8 step and this one interleaved scan by scan in one process, CPU time, best of 4,
busy machine): campus 12 0.59 -> 0.39 ms per scan, crowded 5 0.70 -> 0.50. About half of what is
left is arithmetic (sampled): the prediction's normal draws (~15 %, 4 per particle) and its sin
and sincos per particle (~11 %), the association's likelihood exponentials (~10 %), the means'
sincos per particle (~8 %); the rest is the calls themselves, the chains', the records made.

Session 11 (``fast_predict``, the default; helper TRKFAST): where the step's time went on the
bench's crowded log (~24 tracks of 200 particles, busy machine, CPU per scan of 1.28 ms): the
prediction 0.55 ms (numpy's normal draws ~60 % of it, the compiled pass ~40 %, its sines and
cosines half of that), the association 0.35 (its kernel 0.15, resampling 0.05, the enumeration
0.06, glue 0.05), the best segments and means 0.15 (a sine and cosine per particle), the chains'
vacated test 0.11 (array work over the scan's returns), the observations' records 0.10, the
rest ~0.1 ms of small calls. Now the prediction draws its normals inline (SplitMix64 and a
128-layer ziggurat, ~2.5 ns a draw) and each particle carries its heading's cosine and sine
(``(T, P, 7)`` particles, ``motion_model.TRIG_DIM``), rotated by each scan's turn (the half
turn's cosine and sine by their series), so neither the prediction nor the means call libm's
sine or cosine; this is another random stream, so another tracker, checked on the replays (see
``config.TrackerConfig.fast_predict``). Bit for bit (``tests/tracking/test_trkfast_exact.py``):
the chains' ``vacated`` and ``withheld_fragments`` compiled, the observations' segment records
built with the bounds read once, large chains' outlines mapped into odom only for the returns
kept, and the resampling written into the step's own predicted array instead of a copy of all
of it. Paired (base and new trees alternating, same recorded input, CPU, busy machine): the
bench's crowded log 1.26-1.36 -> 0.71-0.81 ms per scan; in one process, ``fast_predict`` off ->
on: bench log 1.16 -> 0.80, crowded 5 0.66 -> 0.46, campus 12 0.46 -> 0.38 ms. Tried: a
branch-free Taylor sine and cosine instead of libm's in the means (15 -> 12 ns a pair; dropped
for the carried ones), the ziggurat with a branch on the sign bit (~9 ns a draw, a
misprediction every other draw; the signed abscissa has none).

Session 12 (helper TRKGLUE): the glue between the compiled steps, bit for bit
(``tests/tracking/test_trkglue_exact.py``; the replays of campus 12, crowded 5 and the bench's
crowded log, tracker seeds 0/1, give identical observations, track tables, particles and weights
at every scan, and the front end identical frames, samples and ended buffers). The particles live
in a buffer with spare rows (``_particles_view``): the prediction writes in place
(``predict_fast(..., out=)``), new tracks are written after the rows, a deletion moves the kept
rows up (``_compact_rows_kernel``), so no (T, P, 7) copy per scan, new track or deletion (~27 us
each); the observations' records are made in one loop (``SegmentBatch.observations``); the
car-sized chain test and the missed-track check are compiled; numpy's Python-level wrappers
(``flatnonzero``, ``any``, ``full``, ``ones``) give way to the C methods where a scan calls them.
Paired (base tree and this one alternating, recorded input, CPU, best of 3 x 3, busy machine):
the bench's crowded log 0.606 -> 0.587 ms per scan, crowded 5 0.345 -> 0.320, campus 12 0.276 ->
0.248; the bench (best of 3 alternations): tracking 0.668 -> 0.636 ms, the front end 1.175 ->
1.142 ms per scan (23x real time; 50x needs 0.533); the bench's stream alone, 5 alternations (load
~5 on 2 cores, runs vary by 40 %): per the unchanged motion stage's time, tracking 3.54 -> 3.32,
"other" 0.97 -> 0.96 (the front end's glue barely moved). Where the step's ~0.6 ms goes now (bench log,
collaborators timed one by one): the association 0.165 (its kernel ~0.10, the resampling ~0.03,
the clusters of three or more tracks ~0.02), the prediction 0.134 (its kernel: per particle ~13
ns of ziggurat draws, ~12 ns of arithmetic), the chains 0.078 (``moving`` 0.034, ``follow``
0.028, ``release``'s ``np.isin`` 0.011), the records 0.033 (three numpy slices each), new tracks
0.027 and deletions 0.019 (their small arrays still concatenated / indexed), the best segments
0.022, the measurements' values 0.018, the initiator's rule 0.016, the deleter's 0.014, the means
kept 0.012, the HMM step 0.011, the grouping 0.010, the step's own lines ~0.05; the kernels box
~38 arrays a scan (~0.5 us each). Tried: the four normals of 64 particles drawn first, then their
arithmetic (139 -> 144 us per 4800 particles: the arithmetic loop does not vectorise, its series
branch to libm); moving the ``p_seen`` update into the HMM kernel (the exactness tests' trackers
have no ``p_seen`` rows).

Session 13 (helper CROWD): where MOTA is lost. Tracker replay of the session-12 recordings
(/tmp/WALK/c_m02), tracker seed 0, tuning logs (campus 12/77/31, crowded 5/12), moving objects within
30 m, persistent tracks: 11 902 misses, 1 297 false positives, 135 switches (misses are ~88 % of the
loss). Misses by cause (first that applies, /tmp/CROWD/decomp.py): a persistent track's observation
lies within 1 m of the missed object but the track is matched to another object 5 682 (48 %; all but
27 pedestrians: walkers of a group abreast, 0.55 m apart, one segment, one track on its centroid
between them; of those looked at on campus 12 / crowded 5/12, ~75 % one raw segment, ~8 % joined by
the grouping, ~17 % a measurement of their own that the initiator's exclusion keeps from a track);
a track that never ends persistent 1 824 (1 698 of them older than the verdict's age: the motion
detector's weak evidence); no track yet 2 013 (before the object's first persistent match: static-
looking segments 1 007, 655 of them cars starting or slow; 1-2 returns 877, far walkers); no track
between two matches 836 (lost and re-initiated), after the last 186; never tracked 594; a
persistent track alive but not updated (coasting) 579, unconfirmed coasting 188. False positives:
scenery 545, a second persistent track on a moving object 514, 1-2.5 m off a moving object 238.
Switches: the previous track ended (fragmentation / re-initiation) 65, previous track alive and
on another object (crossings, pair swaps) 40, alive but unobserved 30.

Hence ``pair_span_m`` (:func:`split_pairs`; off by default, 0, measured in session 15 below): a measurement whose end returns lie
0.55-1.2 m apart, claimed only by pedestrian-sized tracks (extent <= ``pair_max_extent_m`` 0.5 m,
estimated and maximum speed <= ``peel_max_speed_mps``, >= ``split_min_scans`` updates), is cut at
its best two-run split when the runs' centroids lie >= 0.4 m apart and each run spans <= 0.6 m; the
run that updates no track starts one through the initiator's peeled rule (centroid >= 0.3 m from
every track's mean), and such a track is no duplicate (rule (d)) for ``pair_grace_s`` 0.76 s.
Tracker replay seeds 0-3, base -> on: MOTA tuning 0.720 -> 0.749 (campus 12 0.755 -> 0.755, 77
0.738 -> 0.760, 31 0.741 -> 0.772, crowded 5 0.653 -> 0.702, 12 0.714 -> 0.754), validation 0.779
-> 0.795 (campus 53 0.728 -> 0.745, 44 0.860 -> 0.862, crowded 41 0.749 -> 0.778); IDF1 0.724 ->
0.739 / 0.731 -> 0.737; misses per log 2294 -> 1942, false positives 271 -> 342, switches 29 ->
44; static clutter persistent 0.029 -> 0.025 / 0.027 -> 0.019 (every log <= 0.035); but moving
tracks ending persistent 0.789 -> 0.776 / 0.820 -> 0.792 (more tracks on walkers, more of them
short or weakly flagged), so not a default. Variants (campus 12/77 + crowded 5, seeds 0/1 unless
said): claimed tracks up to 0.7 m extent and no maximum-speed test, seeds 0-3 all logs: tuning
0.745, validation 0.791, false positives 450 (second tracks on cars and bikes), moving persistent
0.762 / 0.771; no grace (a run's track deleted as a duplicate of the pair's centroid track within
~4 scans): crowded 5 moving persistent 0.745 -> 0.574; grace 1.56 s (campus 77 / crowded 5 /
campus 31, seeds 0/1): 0.755 / 0.698 / 0.755 against 0.766 / 0.699 / 0.775, false positives +25 %; ``duplicate_m`` 0.35 instead of the grace:
crowded 5 false positives 503 -> 886; run exclusion 0.2 m (claimed tracks up to 0.7 m): campus 12
/ crowded 5 0.754 / 0.695 against 0.755 / 0.697 at 0.3 m, false positives 138 / 886 against 149 /
753; ``pair_min_gap_m`` 0.1 (the cut between two bodies, not along one surface): campus 77 0.726,
crowded 5 0.678 (most pairs' inner legs are closer than that). Cost (compiled tests,
``_split_pairs_kernel``; the initiator keeps its compiled rules in scans with no cut; replay, one
process, load ~5): crowded 5 0.52-0.54 -> 0.56-0.77 ms per scan, campus 12 0.33-0.36 -> 0.43-0.49
(more tracks; the first, numpy, version cost 0.21 ms per scan on its own).

Session 14 (helper PAIR2): why the cut walker's tracks ended persistent less often. Per track
(/tmp/PAIR2/pb2.py, campus 53, seeds 0-3): the tracks that are not started on a cut run are the
same with the cut as without (46 of 228 moving ones not persistent both ways); of the 38 moving
tracks started on a run, 23 did not end persistent (Redetected in a median 38 % of their scans,
deleted by rule (b), as duplicates, or missed): the far walkers' runs of 1-3 returns with mean
P(dynamic) ~0.5 (the motion detector's weak evidence) and a new track's velocity still unknown.
Two changes, both on when ``pair_span_m`` > 0 (session 14; ``pair_span_m`` itself stays 0: PAIR2's
downstream check on 3201/3202 moved every classification figure within one fold sd, but on the
reproduce pair the labels in CV fell 96.66 -> 95.75 % with 545 -> 600 persistent tracks, and the
tracking stage costs ~30 % more):

- ``pair_inherit_persistency``: a run's track whose parent (the nearest pedestrian-sized track
  within ``pair_parent_m``, the pair's own) is established takes the parent's P maximum once it
  has had ``pair_inherit_min_redetected`` (4) Redetected observations of its own within the
  persistency's ``min_age_s`` (:meth:`Tracker._settle_heirs`): the two were one moving object
  until the cut; a run that does not move itself (a pole, a bag beside a walker) earns nothing.
- ``pair_max_cos`` (0.7): the runs' offset must lie abreast of every claiming track moving at
  0.5 m/s or more (|cos| to its velocity at most 0.7): a walker seen from the side in mid-stride
  spans 0.5-0.65 m along its way, and cutting its legs started false tracks (and swapped the
  identities of two passing walkers in ``test_tracker``).

Tracker replay seeds 0-3, session-13 default (no cut) -> now: MOTA tuning 0.720 -> 0.744,
validation 0.779 -> 0.800 (every log up), IDF1 0.724 -> 0.728 / 0.731 -> 0.736, moving tracks
ending persistent 0.789 -> 0.816 / 0.820 -> 0.827, static clutter 0.029 -> 0.029 / 0.027 ->
0.028; seeds 0-7: MOTA 0.722 -> 0.744 / 0.779 -> 0.800, moving persistent 0.798 -> 0.807 /
0.814 -> 0.826 (crowded 5 0.756 -> 0.754, every other log up). Tried (config.py has the figures):
the parent's velocity particles (MOTA down on crowded 5), its P and P maximum at the start
(clutter 4.6 %), a run's track splittable while young, the P maximum taken only at an update
from ``min_age_s`` on.

Session 15 (helper PAIR3): what the cut cost the unsupervised labels. Laser-only streams of the
tuning pairs 3201/3202 and 3401/3402, tracker seeds 0-2, EM labels of every stamped persistent track
against its true label: tracks not started on a cut run were mislabelled as often
as without the cut (4.4 %, 158 of 3563; off 162 of 3632), the cut runs' own tracks 5 of 110, but the
heirs (the runs' tracks that inherited a verdict) 30 of 253, 27 of them tracks mostly off their walker
(purity <= 0.5: a run on a thing the walker passed, or a track that slid onto scenery, its stamp a
clutter blob labelled car or bike; several lost within 0.5 s, 7-21 updates with a whole-span max
speed of 6-10 m/s), of the other 3 one lost young, two holding both walkers (labelled car). Seed 0 alone moves the labels by +-1 point (3401/3402 off: 96.49, seeds 1/2
94.54 / 94.37), so pairs on and off are compared over seeds. Hence (:meth:`Tracker._settle_heirs`)
an heir takes its parent's P maximum at its first update from ``min_age_s`` on (tracked as long as
any verdict needs) and only while its mean lies within ``pair_parent_m`` of its parent's (still
walking beside it). Heirs 253 -> 176, mislabelled 30 -> 3; labels (track accuracy, mean of seeds
0-2) off / pairs before / pairs now: 3201/3202 95.91 / 95.21 / 96.56, 3401/3402 95.13 / 94.94 /
95.22. Tracker replay seeds 0-3 (pair_span_m 0.55), before -> now: MOTA tuning 0.744 -> 0.741,
validation 0.800 -> 0.799, IDF1 0.728 -> 0.727 / 0.736 -> 0.740, moving tracks ending persistent
0.816 -> 0.799 / 0.827 -> 0.810 (off 0.789 / 0.820: the heirs lost young or left behind no longer
count), static clutter 0.029 -> 0.025 / 0.028 -> 0.023. The timing alone (session 14's try, seed 0
labels): 3201/3202 95.10 -> 95.36, 3401/3402 95.01 -> 95.15. With the rule, ``pair_span_m`` 0.55 is the
default (config.py has the downstream figures: labels, seeds 0-4, off -> on 95.71 -> 96.09 / 94.93 ->
95.23; second held-out pair 3101/3102, labels in CV 96.31 -> 97.22, laser SVM UL 94.4 -> 95.0, the
other figures within one fold sd).

Not landed (session 10, patch kept outside the repo): adaptive particle counts, a settled track
(>= 10 updates, one segment with beta >= 0.9) carrying fewer particles in the first slots of its
row (the rest weighing 0). Tracker replay, tracker seeds 0/1 (seeds 2/3 move the mean by <= 0.005),
MOTA / IDF1 tuning (campus 12/77/31, crowded 5/12) and validation (campus 53/44, crowded 41):
default 200 particles 0.704 / 0.712 and 0.773 / 0.739; settled at 100 (moved at the next routine
resampling) 0.690 / 0.699 and 0.754 / 0.702; with hysteresis (back to 200 below beta 0.3) 0.694 /
0.705 and 0.754 / 0.721; resampled at once 0.685 / 0.676; settled at 50 0.677 / 0.642, at 150
0.691 / 0.703; 100 for every track 0.687 / 0.687 and 0.757 / 0.708; 50 for every track 0.666 /
0.631. Replay time (loaded machine) crowded 5 0.56 -> 0.54 ms per scan at 100 settled, campus 12
0.51 -> 0.43: half of the track-scans never settle (newborn, coasting, ambiguous) and ~0.3 ms per
scan does not depend on the count; the tracks that settle are the well-observed ones MOTA counts.

Session 20 (helper SPEED7; bit for bit: ``tests/pipeline/test_speed7_exact.py`` and the earlier
exactness tests; the bench's front-end stream (observations, segments, samples, frames, ended
buffers: sha1 digests) and the replays of the eight tracker logs, seeds 0-3, identical to
session 19's): each array a compiled call returns is boxed by numba at ~0.35 us (a call into
numba's ``_numba_unpickle`` memo among it; ~55 a scan on the bench's crowded log), against ~0.1 us
for an ``np.empty``, so the best segments' and the HMM step's kernels write into arrays the step
makes (``_best_segments_into``: eleven, ``_hmm_step_into``: four; the returning kernels stay as
their references); the pose's cos / sin and its inverse are taken once per pose (``_pose_cs``,
``_inverse_of``: ``Pose2D.inverse`` ~2.7 us); ``p_seen`` is one ``np.copyto``. With the front end's
part (``pipeline/frontend.py``), HEAD and this tree in one process, interleaved scan by scan, eight
rounds (order alternating; load 5-7 on 2 cores, ~1.09 ms a scan): the front end -0.015 ms a scan,
tracking -0.007 (the unchanged motion stage moved -0.004: the noise). Left in the step (timed
wrappers, same load): the association 0.15 ms, the prediction 0.10, the chains 0.07 (``follow``,
``moving``, ``speed_gate``, ``tick``), the records (``SegmentBatch.observations``, ~1.1 us each), new
tracks 0.04 and deletions 0.02 a scan, ~0.1 ms of the step's own lines and small numpy calls.

Session 21 (helper SPEED8; bit for bit, ``tests/pipeline/test_speed8_exact.py``; the replays of the
eight tracker logs, seeds 0-3, and the bench's front-end stream identical): ``step`` also keeps its
observations as arrays (``last_observed``: their track ids, their measurements' indices into the
scan's batch, the batch, the pose; the front end gathers from them instead of reading the records)
and ``travel_min_m``'s farthest travel is one compiled call (``_travel_kernel``, nine numpy calls
before); the chains' arrays keep spare rows (``MotionChains._new`` writes a new chain there,
``_keep`` compacts in place: ~40 -> ~18 and ~26 -> ~20 us a call, loaded). Timed wrappers on the
bench's crowded log (load ~1.5-3): the association 0.105 ms a scan (its kernel ~0.08, the
resampling 0.02), the prediction 0.078, the records 0.023, new tracks 0.020, the chains' ``follow``
0.018 (its general path, a new track's first link, ~15 % of the scans: ~55 us each), ``moving``
0.010, the deletions 0.010, the measurements' values 0.012, the best segments 0.012; numba's
dispatch is ~0.05 us an argument and boxing ~0.35 us a returned array, so the per-call glue is
~1-3 us a kernel.

Session 22 (helper SPEED9; bit for bit, ``tests/tracking/test_speed9_exact.py``; the bench stream's
digests and the eight tracker logs' replays, seeds 0-3, identical): fewer compiled calls a scan,
their dispatch and the Python between them gone. The chains' follow, speed gate and motion test
are one call (``MotionChains.follow_gate_moving``; ``_chain_tests_one_call``), the best segments
take ``travel_min_m``'s travel (``_best_segments_travel_into``), the HMM step Y's speed part on the
gate speed and the updated tracks' P seen (``_hmm_step_seen_into``); ``chains._vacated_kernel``
skips ``hypot`` / ``arctan2`` / the wrap where cheap bounds decide, and the centroid noise's record
runs in the HMM step's call (``_observe_hmm_step_into``; with the front end's gather, slot look-up,
pool room and edge-occlusion flags in one call). Measured on the bench's crowded log, HEAD and this
tree in one process, interleaved scan by scan, 12 rounds (load ~1): the front end 1.022 -> 0.992
ms a scan (median; every round faster, by 0.0004-0.048 and one 0.21), tracking 0.613 -> 0.591,
the other stages unchanged (the same at load 2-4.6 before the last two calls were folded: 0.737
-> 0.708). Alone, the tracking stage gains most when its caches are cold: 24 passes of each tree
alternating at load 3-4.6, median 375 -> 353 us a scan (min 328 -> 315); 40 passes at load ~0.6,
median 394 -> 371, but the fastest passes equal (min 344 -> 345). The bench, five alternating runs
of each tree (load 1.0-1.3): front end median 0.918 -> 0.802, min 0.682 -> 0.635 ms; tracking over
the unchanged stages (reading + motion + segmentation) 2.077 -> 2.072 (at load 2-4.6 before:
2.118 -> 2.024): within the runs' noise; the bench's MOTA 0.6694 against Stone Soup's 0.3888
unchanged. Why
calls: in the stream a small kernel costs ~2-3 us beyond its work (CPU time of ``_travel_kernel``,
``_oldest_missed_kernel``: dispatch ~0.3 us plus ~0.08 us an array argument and ~0.5 us a
returned array, microbenchmark, and its code and data cold), and the step's Python and numpy
glue, timed as the step minus its 18.8 kernels a scan (the timers' own calls included), was about
as large as the kernels (~0.3 of 0.66 ms, loaded). The kernels
themselves run ~2x their warm time in the stream (the association 45 -> 86-100 us, the motion
detector 65 -> 110-145, the resampling 13.5 -> 28: the particles and the interpreter's working set
do not stay in the 1 MB L2 over a scan on a loaded machine). Measured, not kept: the motion
detector's seven returned arrays written into the caller's instead (``np.empty`` and the slices
cost what the boxing saved: 2.9 -> 2.4-2.7 us in a microbenchmark, the stage +3 us, noise);
four tracks' in-order sums side by side for the association's means and spreads (7.4 -> 7.2 us)
and the weighted means (7.7 -> 7.7-8.2): those passes are bound by reading the particles.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numba import njit

from trackstamp.records import Pose2D, Segment, SegmentBatch, TrackObservation
from trackstamp.tracking.association import SampleJPDA
from trackstamp.tracking.association import _pairwise_sum as _assoc_pairwise_sum
from trackstamp.tracking.backfill import PreBirthBackfill
from trackstamp.tracking.centroid_noise import CentroidJitter, TrackSigmaJPDA
from trackstamp.tracking.centroid_noise import _observe_kernel as _centroid_observe_kernel
from trackstamp.tracking.chains import MotionChains, vacated
from trackstamp.tracking.chains import _compact_kernel as _compact_rows_kernel
from trackstamp.tracking.deleter import PersistencyDeleter
from trackstamp.tracking.handover import IdentityHandover
from trackstamp.tracking.initiator import DynamicSegmentInitiator, _Blocks
from trackstamp.tracking.measurements import (
    _scan_stats_kernel,
    group_batch,
    kth_largest_at_least,
    peel_claimed,
    segment_stats,
    split_claimed,
    withheld_fragments,
)
from trackstamp.tracking.motion_model import (
    STATE_DIM,
    TRIG_DIM,
    CoordinatedTurnModel,
    _weighted_mean_kernel,
    generator_state,
    weighted_mean_state,
    with_trig,
)
from trackstamp.tracking.persistency import HMMPersistency, forward_update_kernel

logger = logging.getLogger(__name__)

_HISTORY_SLOTS = 6
"""Centroids kept per track for the displacement part of Y_k (see ``Tracker._record``)."""


_NO_ROWS = np.zeros(0, dtype=np.int64)
_NO_F8 = np.zeros(0)
_NO_ROWS.flags.writeable = False

_FAST_RECORDS = (not hasattr(TrackObservation, "__post_init__") and not hasattr(TrackObservation, "__slots__")
                 and TrackObservation.__dataclass_params__.frozen)


def _observation(stamp_s: float, track_id: int, segment: Segment, odom_T_base: Pose2D, speed_mps: float,
                 redetected: bool, persistency: float) -> TrackObservation:
    """A TrackObservation without the frozen dataclass's ``__init__`` (its fields set at once; it
    checks nothing: ~0.5 instead of ~2.5 us, ~5 a scan); the constructor if the record changes."""
    if not _FAST_RECORDS:
        return TrackObservation(stamp_s, track_id, segment, odom_T_base, speed_mps, redetected, persistency)
    obs = object.__new__(TrackObservation)
    obs.__dict__.update(stamp_s=stamp_s, track_id=track_id, segment=segment, odom_T_base=odom_T_base,
                        speed_mps=speed_mps, redetected=redetected, persistency=persistency)
    return obs


def _filled(shape, value, dtype=np.float64) -> np.ndarray:
    """``np.full(shape, value, dtype)`` without its Python-level wrapper (``empty`` and ``fill``:
    the same array; ~7 a new track)."""
    a = np.empty(shape, dtype=dtype)
    a.fill(value)
    return a


@njit(cache=True, error_model="numpy")
def _split_pairs_kernel(pts, bounds, track_pos, splittable, claim_m, min_span_m, max_span_m, min_sep_m,
                        part_max_span_m, min_points, min_gap_m, cuts, track_vel, max_cos,
                        dir_min_speed):  # pragma: no cover - compiled
    """:func:`split_pairs`'s tests per measurement: ``cuts[j]`` the return index where measurement j
    is cut (0: not cut); returns how many are cut."""
    m = bounds.size - 1
    t = track_pos.shape[0]
    n_cut = 0
    for j in range(m):
        s, e = bounds[j], bounds[j + 1]
        n = e - s
        if n < 2 * min_points:
            continue
        span = np.hypot(pts[e - 1, 0] - pts[s, 0], pts[e - 1, 1] - pts[s, 1])
        if span < min_span_m or span > max_span_m:
            continue
        claimed = False
        ok = True
        for i in range(t):
            for r in range(s, e):
                dx, dy = pts[r, 0] - track_pos[i, 0], pts[r, 1] - track_pos[i, 1]
                if dx * dx + dy * dy <= claim_m * claim_m:
                    claimed = True
                    if not splittable[i]:
                        ok = False
                    break
        if not claimed or not ok:
            continue
        # the best cut in beam order: least summed squared distance of both runs to their centroids
        sx = sy = sq = 0.0
        tx = ty = tq = 0.0
        for r in range(s, e):
            tx += pts[r, 0]
            ty += pts[r, 1]
            tq += pts[r, 0] ** 2 + pts[r, 1] ** 2
        best, kb = np.inf, 0
        for k in range(1, n - min_points + 1):
            x, y = pts[s + k - 1, 0], pts[s + k - 1, 1]
            sx += x
            sy += y
            sq += x * x + y * y
            if k < min_points:
                continue
            rx, ry, rq = tx - sx, ty - sy, tq - sq
            cost = (sq - (sx * sx + sy * sy) / k) + (rq - (rx * rx + ry * ry) / (n - k))
            if cost < best:
                best, kb = cost, k
        if kb == 0:
            continue
        c1x, c1y = 0.0, 0.0
        for r in range(s, s + kb):
            c1x += pts[r, 0]
            c1y += pts[r, 1]
        c1x /= kb
        c1y /= kb
        c2x, c2y = (tx - c1x * kb) / (n - kb), (ty - c1y * kb) / (n - kb)
        if (np.hypot(c1x - c2x, c1y - c2y) < min_sep_m
                or np.hypot(pts[s + kb - 1, 0] - pts[s, 0], pts[s + kb - 1, 1] - pts[s, 1]) > part_max_span_m
                or np.hypot(pts[e - 1, 0] - pts[s + kb, 0], pts[e - 1, 1] - pts[s + kb, 1]) > part_max_span_m):
            continue
        if min_gap_m > 0:
            steps = np.empty(n - 1)
            for r in range(n - 1):
                steps[r] = np.hypot(pts[s + r + 1, 0] - pts[s + r, 0], pts[s + r + 1, 1] - pts[s + r, 1])
            gap = steps[kb - 1]
            if gap < min_gap_m or gap < 2.0 * np.median(steps):
                continue
        if max_cos < 1.0:  # abreast, not one walker's stride along its way
            sep = np.hypot(c1x - c2x, c1y - c2y)
            along = False
            for i in range(t):
                vx, vy = track_vel[i, 0], track_vel[i, 1]
                sp = np.hypot(vx, vy)
                if not sp >= dir_min_speed:
                    continue
                for r in range(s, e):
                    dx, dy = pts[r, 0] - track_pos[i, 0], pts[r, 1] - track_pos[i, 1]
                    if dx * dx + dy * dy <= claim_m * claim_m:
                        if abs((c1x - c2x) * vx + (c1y - c2y) * vy) > max_cos * sep * sp:
                            along = True
                        break
            if along:
                continue
        cuts[j] = s + kb
        n_cut += 1
    return n_cut


def split_pairs(batch: SegmentBatch, track_pos_base_m: np.ndarray, splittable: np.ndarray, claim_m: float,
                min_span_m: float, max_span_m: float, min_sep_m: float, part_max_span_m: float,
                min_points: int = 2, min_gap_m: float = 0.0, track_vel_base_mps: np.ndarray | None = None,
                max_cos: float = 1.0, dir_min_speed_mps: float = 0.5) -> tuple[SegmentBatch, np.ndarray]:
    """Cut measurements of two walkers abreast in two: (the new batch, (M',) bool: block is a
    part of a cut measurement).

    A measurement is cut when its end returns (beam order) lie ``min_span_m`` to ``max_span_m``
    apart, at least one track claims it (a return within ``claim_m`` of the track's predicted
    mean, ``track_pos_base_m`` (T, 2) base_link) and every claiming track is ``splittable`` (T,)
    (pedestrian-sized, slow, updated a few times: a bike's or a car's end keeps its
    measurement), and its best cut in beam order (two runs of at least ``min_points`` returns,
    least summed squared distance to their centroids) gives centroids at least ``min_sep_m``
    apart and runs whose end returns lie at most ``part_max_span_m`` apart (walker-sized); with
    ``min_gap_m > 0`` the two returns beside the cut must also lie at least that far apart and
    twice the measurement's median spacing of neighbouring returns (two bodies, not one surface:
    a bike's frame, a car's side). With ``max_cos < 1`` and ``track_vel_base_mps`` (T, 2) the
    runs' centroids must also lie abreast of every claiming track moving at ``dir_min_speed_mps``
    or faster: |cos| of the angle between their offset and its velocity at most ``max_cos`` (a
    walker seen from the side, legs apart in mid-stride, spans 0.5-0.65 m along its way).

    Why: simulated groups walk 0.55 m abreast; the two walkers' inner legs are closer than the
    0.3 m segmentation, so they are one segment, and one track sits on its centroid between
    them, matched to one walker while the other is missed (session 13, the largest part of the
    misses: CROWD). A single walker's segment spans at most ~0.5 m in 95 % of scans, a pair's
    0.5-1.0 m. The runs are blocks of their own; the initiator treats them as peeled blocks
    (a second track may start on the run that updated no track).
    """
    m = len(batch)
    flags = np.zeros(m, dtype=bool)
    if track_pos_base_m.shape[0] == 0 or m == 0:
        return batch, flags
    pts, bounds = batch.points_base_m, batch.bounds
    cuts = np.zeros(m, dtype=np.int64)  # per measurement: the cut's return index (0: not cut)
    n_cut = _split_pairs_kernel(pts, bounds, np.ascontiguousarray(track_pos_base_m, dtype=np.float64),
                                np.asarray(splittable, dtype=np.bool_), float(claim_m), float(min_span_m),
                                float(max_span_m), float(min_sep_m), float(part_max_span_m), int(min_points),
                                float(min_gap_m), cuts,
                                np.zeros((0, 2)) if track_vel_base_mps is None else
                                np.ascontiguousarray(track_vel_base_mps, dtype=np.float64),
                                float(max_cos) if track_vel_base_mps is not None else 1.0, float(dir_min_speed_mps))
    if n_cut == 0:
        return batch, flags
    cut_of = np.flatnonzero(cuts)
    cuts = cuts[cut_of]
    new_bounds = np.sort(np.concatenate([bounds, np.asarray(cuts, dtype=np.int64)]))
    out = SegmentBatch.trusted(batch.stamp_s, pts, batch.beam_indices, batch.p_dynamic, new_bounds)
    was_cut = np.zeros(m, dtype=bool)
    was_cut[cut_of] = True
    # block i of the new batch comes from old measurement searchsorted(bounds, start_i, 'right') - 1
    src = np.searchsorted(bounds, new_bounds[:-1], side="right") - 1
    return out, was_cut[src]


_OVERWRITING_ASSOCIATE = (SampleJPDA.associate, TrackSigmaJPDA.associate)
"""The associator's method that may resample into the step's predicted array (``overwrite_particles``)."""

@njit(cache=True, error_model="numpy")
def _after_update_kernel(stamp, min_age, p_delete, has_m, updated, radius_best, speed, p, t_start, n_steps,
                         t_last_step, p_max, low_since, t_last_update, n_scans, extent,
                         max_speed):  # pragma: no cover - compiled
    """:meth:`Tracker.step`'s bookkeeping after the HMM update, per track in place: the step
    count and stamps, the P maximum from ``min_age`` on, the stamp since which P is low, the
    updated tracks' counts, extents and maximum speeds; ``np.maximum`` as ``a if a >= b or a is
    NaN else b`` (NaN wins), so the values of the numpy expressions bit for bit."""
    for i in range(p.shape[0]):
        n_steps[i] += 1
        t_last_step[i] = stamp
        enough = (stamp - t_start[i]) >= min_age
        if enough:
            a, b = p_max[i], p[i]
            p_max[i] = a if (a >= b or a != a) else b
        if p[i] < p_delete:
            if low_since[i] != low_since[i]:
                low_since[i] = stamp
        else:
            low_since[i] = np.nan
        if updated[i]:
            t_last_update[i] = stamp
            n_scans[i] += 1
            if has_m:
                a, b = 0.95 * extent[i], radius_best[i]
                extent[i] = a if (a >= b or a != a) else b
            if enough:
                a, b = max_speed[i], speed[i]
                max_speed[i] = a if (a >= b or a != a) else b


@njit(cache=True, error_model="numpy")
def _travel_kernel(updated, z, first_xy, travel):  # pragma: no cover - compiled
    """``travel[k] = np.maximum(travel[k], np.hypot(*(z[k] - first_xy[k]).T))`` for the updated
    tracks k, in place: the same subtraction, ``np.hypot`` (the compiled one is numpy's: the best
    segments' speeds take it too) and ``np.maximum``'s NaN rule (``a if a >= b or a is NaN else
    b``). One call instead of nine numpy calls (~10 us a scan on the bench's crowded log)."""
    for i in range(updated.shape[0]):
        if updated[i]:
            h = np.hypot(z[i, 0] - first_xy[i, 0], z[i, 1] - first_xy[i, 1])
            a = travel[i]
            travel[i] = a if (a >= h or a != a) else h


@njit(cache=True, error_model="numpy")
def _best_segments_travel_into(beta, particles, weights, dynamic, mean_pdyn, centroids, radius, min_beta, min_speed,
                               chain_min_p_dynamic, beta_sum, best, updated, taken, pos, vel, speed, redetected, z,
                               radius_best, chain_test, first_xy, travel):  # pragma: no cover - compiled
    """:func:`_best_segments_into`, then ``travel_min_m``'s :func:`_travel_kernel` on its ``updated``
    and ``z``, in one call (session 22: a dispatch fewer a scan; the same values)."""
    _best_segments_into(beta, particles, weights, dynamic, mean_pdyn, centroids, radius, min_beta, min_speed,
                        chain_min_p_dynamic, beta_sum, best, updated, taken, pos, vel, speed, redetected, z,
                        radius_best, chain_test)
    _travel_kernel(updated, z, first_xy, travel)


@njit(cache=True)
def _oldest_missed_kernel(t_last_update, stamp, max_missed):  # pragma: no cover - compiled
    """``stamp - t_last_update.min() > max_missed`` for T >= 1 tracks (``min``: NaN wins, as
    numpy's), without the reduction's dispatch (every scan: whether rule (a) can drop a track)."""
    lo = t_last_update[0]
    for i in range(t_last_update.shape[0]):
        x = t_last_update[i]
        if x != x:
            return False
        if x < lo:
            lo = x
    return stamp - lo > max_missed


@njit(cache=True)
def _large_chain_test_kernel(radius_best, updated, redetected, speed, mean_pdyn, best, max_radius, min_speed,
                             min_p_dynamic, chain_test):  # pragma: no cover - compiled
    """:meth:`Tracker.step`'s chain test for car-sized measurements, in place: where ``radius_best >
    max_radius``, ``updated & ~redetected & (speed >= min_speed) & (mean_pdyn[best] >= min_p_dynamic)``
    (the ``np.where`` of :meth:`Tracker._large_chain_test_reference`, the same comparisons)."""
    for i in range(chain_test.shape[0]):
        if radius_best[i] > max_radius:
            chain_test[i] = (updated[i] and not redetected[i] and speed[i] >= min_speed
                             and mean_pdyn[best[i]] >= min_p_dynamic)


@njit(cache=True, error_model="numpy")
def _best_segments_kernel(beta, particles, weights, dynamic, mean_pdyn, centroids, radius, min_beta, min_speed,
                          chain_min_p_dynamic):  # pragma: no cover - compiled
    """:meth:`Tracker.step` from the betas to the chains' test (session 9), for T >= 1 tracks: the
    column sums of ``beta`` (as ``beta.sum(axis=0)``: row after row, or for one column numpy's
    pairwise sum of it), each track's most probable segment (``np.argmax``: the first maximum, a
    NaN first), whether it updates the track, the segments taken, the tracks' means
    (``_weighted_mean_kernel``) and speeds (``np.hypot``), Y's dynamic part, the best segments'
    centroids and radii, and the tracks the chains' test may still make Redetected (before the
    chain look-up): (beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best,
    chain_test). Its arrays made here and boxed on return: the reference of
    :func:`_best_segments_into`, which ``Tracker._best_segments`` calls with arrays of its own."""
    t, m = beta.shape
    beta_sum, taken = np.empty(m), np.empty(m, dtype=np.bool_)
    best, updated = np.empty(t, dtype=np.int64), np.empty(t, dtype=np.bool_)
    pos, vel, z = np.empty((t, 2)), np.empty((t, 2)), np.empty((t, 2))
    speed, radius_best = np.empty(t), np.empty(t)
    redetected, chain_test = np.empty(t, dtype=np.bool_), np.empty(t, dtype=np.bool_)
    _best_segments_into(beta, particles, weights, dynamic, mean_pdyn, centroids, radius, min_beta, min_speed,
                        chain_min_p_dynamic, beta_sum, best, updated, taken, pos, vel, speed, redetected, z,
                        radius_best, chain_test)
    return beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best, chain_test


@njit(cache=True, error_model="numpy")
def _best_segments_into(beta, particles, weights, dynamic, mean_pdyn, centroids, radius, min_beta, min_speed,
                        chain_min_p_dynamic, beta_sum, best, updated, taken, pos, vel, speed, redetected, z,
                        radius_best, chain_test):  # pragma: no cover - compiled
    """:func:`_best_segments_kernel`'s values written into the caller's arrays (any content: every
    element is written; session 20): eleven arrays a scan not boxed by numba on return (~0.35 us
    each, a ``numba_unpickle`` call among it, against ~0.1 us for an ``np.empty``)."""
    t, m = beta.shape
    for j in range(m):
        beta_sum[j] = 0.0
        taken[j] = False
    if m == 1:
        col = np.empty(t)
        for i in range(t):
            col[i] = beta[i, 0]
        beta_sum[0] = _assoc_pairwise_sum(col, t)
    elif m > 1:
        for j in range(m):
            beta_sum[j] = beta[0, j]
        for i in range(1, t):
            for j in range(m):
                beta_sum[j] = beta_sum[j] + beta[i, j]
    _weighted_mean_kernel(particles, weights, pos, vel)
    for i in range(t):
        speed[i] = np.hypot(vel[i, 0], vel[i, 1])
        k = 0
        top = 0.0
        if m:
            top = beta[i, 0]
            if top == top:
                for j in range(1, m):
                    v = beta[i, j]
                    if v != v:
                        k, top = j, v
                        break
                    if v > top:
                        k, top = j, v
        best[i] = k
        updated[i] = top >= min_beta
        redetected[i] = False
        chain_test[i] = False
        z[i, 0] = 0.0
        z[i, 1] = 0.0
        radius_best[i] = 0.0
        if m:
            z[i, 0] = centroids[k, 0]
            z[i, 1] = centroids[k, 1]
            radius_best[i] = radius[k]
            if updated[i]:
                taken[k] = True
                redetected[i] = dynamic[k]
            chain_test[i] = (updated[i] and not redetected[i] and speed[i] >= min_speed
                             and mean_pdyn[k] >= chain_min_p_dynamic)


@njit(cache=True, error_model="numpy")
def _hmm_step_kernel(stamp, min_speed, transition_matrix, observation_model, min_age, p_delete, threshold, has_m,
                     updated, radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max, low_since,
                     t_last_update, n_scans, extent, max_speed, small_extent, small_speed):  # pragma: no cover
    """:meth:`Tracker.step` from Y to the deleter (session 9): Y's speed part (``redetected`` in
    place), the HMM update (``forward_update_kernel``), ``_after_update_kernel``'s bookkeeping, and
    per track what the deleter and the initiator read: (P(Persistent) (T,), established (T,),
    extent capped at 3 m as ``np.minimum`` (T,), :meth:`Tracker._small` (T,)). Its arrays made
    here and boxed on return: the reference of :func:`_hmm_step_into` (``Tracker._hmm_step``'s)."""
    t = p.shape[0]
    p_new, extent3 = np.empty(t), np.empty(t)
    established, small = np.empty(t, dtype=np.bool_), np.empty(t, dtype=np.bool_)
    _hmm_step_into(stamp, min_speed, transition_matrix, observation_model, min_age, p_delete, threshold, has_m,
                   updated, radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max, low_since,
                   t_last_update, n_scans, extent, max_speed, small_extent, small_speed, p_new, established, extent3,
                   small)
    return p_new, established, extent3, small


@njit(cache=True, error_model="numpy")
def _hmm_step_into(stamp, min_speed, transition_matrix, observation_model, min_age, p_delete, threshold, has_m,
                   updated, radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max, low_since,
                   t_last_update, n_scans, extent, max_speed, small_extent, small_speed, p_new, established, extent3,
                   small):  # pragma: no cover - compiled
    """:func:`_hmm_step_kernel`'s values written into the caller's (T,) arrays ``p_new``,
    ``established``, ``extent3``, ``small`` (any content: every element is written; session 20,
    as :func:`_best_segments_into`: four arrays a scan not boxed on return)."""
    t = p.shape[0]
    for i in range(t):
        redetected[i] = redetected[i] and speed[i] >= min_speed
    forward_update_kernel(p, redetected, transition_matrix, observation_model, p_new)
    _after_update_kernel(stamp, min_age, p_delete, has_m, updated, radius_best, speed, p_new, t_start, n_steps,
                         t_last_step, p_max, low_since, t_last_update, n_scans, extent, max_speed)
    for i in range(t):
        established[i] = p_max[i] >= threshold
        e = extent[i]
        extent3[i] = e if (e <= 3.0 or e != e) else 3.0
        small[i] = e <= small_extent and speed[i] <= small_speed


@njit(cache=True, error_model="numpy")
def _hmm_step_seen_into(stamp, min_speed, y_speed, transition_matrix, observation_model, min_age, p_delete, threshold,
                        has_m, updated, radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max,
                        low_since, t_last_update, n_scans, extent, max_speed, small_extent, small_speed, p_new,
                        established, extent3, small, p_seen):  # pragma: no cover - compiled
    """``Tracker._hmm_step``'s work with the step's numpy calls around it in the same call (session
    22): with ``y_speed`` (T,) (empty: none) Y's speed part on it first (``redetected &= y_speed >=
    min_speed``; the HMM kernel then passes every track with a speed: ``-inf``), then
    :func:`_hmm_step_into`, then ``np.copyto(p_seen, p_new, where=updated)``: the same values."""
    if y_speed.shape[0]:
        for i in range(redetected.shape[0]):
            redetected[i] = redetected[i] and y_speed[i] >= min_speed
        min_speed = -np.inf
    _hmm_step_into(stamp, min_speed, transition_matrix, observation_model, min_age, p_delete, threshold, has_m,
                   updated, radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max, low_since,
                   t_last_update, n_scans, extent, max_speed, small_extent, small_speed, p_new, established, extent3,
                   small)
    for i in range(updated.shape[0]):
        if updated[i]:
            p_seen[i] = p_new[i]


@njit(cache=True, error_model="numpy")
def _observe_hmm_step_into(known, c_t, c_xy, c_head, ids, emit, c_stamp, z, stamp, min_speed, y_speed,
                           transition_matrix, observation_model, min_age, p_delete, threshold, has_m, updated,
                           radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max, low_since,
                           t_last_update, n_scans, extent, max_speed, small_extent, small_speed, p_new, established,
                           extent3, small, p_seen):  # pragma: no cover - compiled
    """The centroid noise's record of the reporting tracks' centroids (``centroid_noise._observe_kernel``
    on ``CentroidJitter.observe_state``'s arrays: ``ids``, ``emit``, ``z``), then
    :func:`_hmm_step_seen_into`, in one call (session 22); returns the first's verdict (False:
    nothing recorded, the caller runs ``CentroidJitter.observe``; the two touch disjoint state)."""
    ok = _centroid_observe_kernel(known, c_t, c_xy, c_head, ids, emit, c_stamp, z)
    _hmm_step_seen_into(stamp, min_speed, y_speed, transition_matrix, observation_model, min_age, p_delete, threshold,
                        has_m, updated, radius_best, speed, redetected, p, t_start, n_steps, t_last_step, p_max,
                        low_since, t_last_update, n_scans, extent, max_speed, small_extent, small_speed, p_new,
                        established, extent3, small, p_seen)
    return ok


@dataclass(frozen=True)
class TrackSummary:
    """One track, for ``tracks.parquet``.

    ``n_scans`` counts the scans where a segment updated the track, ``n_steps`` its HMM steps;
    ``persistency`` is the maximum of P(Persistent) over the HMM steps at which the track was at
    least the persistency's ``min_age_s`` old (stamp minus ``t_start_s``; the last value for a
    track whose last step came younger), ``persistent`` is ``persistency >= threshold`` for a
    track that reached that age (and :meth:`HMMPersistency.verdict`'s rule for one last updated
    younger), except for a track that never got ``travel_min_m`` from its first centroid over at
    least ``travel_min_age_s`` of updates (not persistent: scenery jittering in place; session 20,
    ``TrackerConfig.travel_min_m``). ``max_speed_mps`` is the largest estimated speed at an update
    from that age on (0 before).
    """

    track_id: int
    t_start_s: float
    t_end_s: float
    n_scans: int
    n_steps: int
    persistency: float
    persistent: bool
    max_speed_mps: float



@dataclass
class _Heir:
    """A track started on a cut run (``pair_inherit_persistency``): its parent's P maximum, its own
    Redetected observations so far (the first counts), its start stamp (s) and its parent's track id
    (the heir inherits only beside it: :meth:`Tracker._settle_heirs`)."""

    parent_p_max: float
    redetected: int
    born_s: float
    parent_id: int

class Tracker:
    """Sample-based JPDA multi-target tracker with HMM persistency; see the module docstring.

    ``step(stamp_s, segments, odom_T_base)`` -> the TrackObservations of this scan.
    """

    _compiled = True
    """The step's phases as compiled calls (False: the numpy reference, for the exactness tests)."""
    _chain_tests_one_call = True
    """With ``chain_speed_min_span_s``, the chains' follow, speed gate and motion test as one compiled
    call (``MotionChains.follow_gate_moving``; after the follow's general path the last two as one,
    ``speed_gate_moving``; session 22; False: the three calls with the indexing between them, the
    same values: ``tests/tracking/test_speed9_exact.py``)."""

    def __init__(self, motion_model: CoordinatedTurnModel, associator: SampleJPDA,
                 initiator: DynamicSegmentInitiator, deleter: PersistencyDeleter,
                 persistency: HMMPersistency, assoc_min_beta: float = 0.3,
                 redetect_p_dynamic: float = 0.6, group_m: float = 0.8,
                 random_state: int | None = 0, redetect_min_speed_mps: float = 0.0,
                 redetect_kth: int = 3, redetect_kth_p_dynamic: float = 1.0,
                 redetect_displacement_m: float = 0.0, redetect_window_s: float = 1.0,
                 redetect_max_radius_m: float = np.inf, split_margin_m: float = 0.0,
                 split_min_scans: int = 5, redetect_vacated_m: float = 0.0, group_lag: int = 1,
                 group_lag_m: float = 0.8, init_rule_dynamic: bool = False, peel_m: float = 0.0,
                 peel_max_extent_m: float = 0.7, peel_max_speed_mps: float = 2.5,
                 peel_min_points: int = 2, revive_s: float = 0.0, revive_gate_m: float = 1.0,
                 revive_gate_mps: float = 0.5, chains: MotionChains | None = None,
                 chain_redetect_all: bool = False, chain_min_p_dynamic: float = 0.0,
                 chain_large_min_p_dynamic: float = 0.0, withhold_ratio: float = 0.0,
                 withhold_min_extent_m: float = 0.15, withhold_after_s: float = 0.2,
                 fast_predict: bool = False, centroid_noise: CentroidJitter | None = None,
                 pair_span_m: float = 0.0, pair_max_span_m: float = 1.2, pair_min_sep_m: float = 0.4,
                 pair_part_max_span_m: float = 0.6, pair_claim_m: float = 0.5,
                 pair_exclusion_m: float = 0.3, pair_grace_s: float = 0.76, pair_min_gap_m: float = 0.0,
                 pair_max_extent_m: float = 0.5, pair_inherit_persistency: bool = False,
                 pair_inherit_min_redetected: int = 4, pair_parent_m: float = 1.2, pair_max_cos: float = 1.0,
                 pair_dir_min_speed_mps: float = 0.5, centre_inherit: bool = False,
                 chain_speed_min_span_s: float = 0.0, centre_heir_min_age_s: float = 0.0,
                 centre_heir_walkers: bool = False, travel_min_m: float = 0.0,
                 travel_min_age_s: float = 2.0, centre_inherit_with_pairs: bool = False,
                 backfill: PreBirthBackfill | None = None, handover: IdentityHandover | None = None) -> None:
        self.motion_model = motion_model
        self.handover = handover
        """Which new track continues which ended established one (``tracking/handover.py``; None: off);
        :attr:`handovers` reads its decisions."""
        self._finishing = False
        self.backfill = backfill
        """Each new track's measurements from before its birth, found once it is a little older
        (``tracking/backfill.py``; None: off)."""
        self.last_backfilled: list[TrackObservation] = []
        """The last step's backfilled observations (stamps before their tracks' births; oldest
        first per track)."""
        self.centroid_noise = centroid_noise  # per-track association sigma (helper DATMO)
        self.associator = associator
        self.initiator = initiator
        self.deleter = deleter
        self.persistency = persistency
        self.assoc_min_beta = assoc_min_beta
        self.redetect_p_dynamic = redetect_p_dynamic
        self.redetect_min_speed_mps = redetect_min_speed_mps
        self.redetect_kth = redetect_kth
        self.redetect_kth_p_dynamic = redetect_kth_p_dynamic
        self.redetect_displacement_m = redetect_displacement_m
        self.redetect_window_s = redetect_window_s
        self.redetect_max_radius_m = redetect_max_radius_m
        self.split_margin_m = split_margin_m
        self.split_min_scans = split_min_scans
        self.redetect_vacated_m = redetect_vacated_m
        self.group_m = group_m
        self.group_lag = group_lag
        self.group_lag_m = group_lag_m
        self.init_rule_dynamic = init_rule_dynamic
        self.peel_m = peel_m
        self.peel_max_extent_m = peel_max_extent_m
        self.peel_max_speed_mps = peel_max_speed_mps
        self.peel_min_points = peel_min_points
        self.revive_s = revive_s
        self.revive_gate_m = revive_gate_m
        self.revive_gate_mps = revive_gate_mps
        self.chains = chains if chains is not None else MotionChains()
        self.chain_redetect_all = chain_redetect_all
        self.chain_min_p_dynamic = chain_min_p_dynamic
        self.chain_large_min_p_dynamic = chain_large_min_p_dynamic
        self.chain_speed_min_span_s = chain_speed_min_span_s  # > 0: Y's and the deleter's speed (see step)
        self.withhold_ratio = withhold_ratio
        self.withhold_min_extent_m = withhold_min_extent_m
        self.withhold_after_s = withhold_after_s
        self.fast_predict = fast_predict
        self.pair_span_m = pair_span_m  # split_pairs (0: off)
        self.pair_max_span_m = pair_max_span_m
        self.pair_min_sep_m = pair_min_sep_m
        self.pair_part_max_span_m = pair_part_max_span_m
        self.pair_claim_m = pair_claim_m
        self.pair_exclusion_m = pair_exclusion_m
        self.pair_grace_s = pair_grace_s
        self.pair_min_gap_m = pair_min_gap_m
        self.pair_max_extent_m = pair_max_extent_m
        self.pair_inherit_persistency = pair_inherit_persistency  # a run's track: its parent's P maximum ...
        self.pair_inherit_min_redetected = pair_inherit_min_redetected  # ... after this many own Redetected
        self.pair_parent_m = pair_parent_m  # ... the parent: the nearest pedestrian-sized track this close
        self.pair_max_cos = pair_max_cos  # the runs abreast of a claiming track's velocity (1: not checked)
        self.pair_dir_min_speed_mps = pair_dir_min_speed_mps  # ... of one at least this fast
        self.centre_inherit = centre_inherit  # a centre-rule track beside a walker: an heir, as a cut run's
        self.centre_inherit_with_pairs = centre_inherit_with_pairs  # ... also with split_pairs on
        self.centre_heir_min_age_s = centre_heir_min_age_s  # ... settled at this age (0: persistency.min_age_s)
        self.centre_heir_walkers = centre_heir_walkers  # ... only when it and its parent walk (never fast)
        self.travel_min_m = travel_min_m  # > 0: a track that stayed this close to its birth is not persistent ...
        self.travel_min_age_s = travel_min_age_s  # ... though updated over at least this long (_summary)
        self._pair_heirs: dict[int, _Heir] = {}  # a cut run's track id -> what it may inherit
        self._pair_born: dict[int, float] = {}  # id -> stamp of tracks started on a cut run (pair_grace_s)
        self.random_state = random_state
        self._rng = np.random.default_rng(random_state)
        self._noise_state = generator_state(random_state)  # the fused prediction's generator (fast_predict)
        self._next_id = 0
        self._last_stamp_s: float | None = None
        self._last_pose_cs: tuple | None = None  # (pose, cos, sin, inverse or None): _pose_cs, _inverse_of
        p = initiator.n_particles
        # the fused prediction carries each heading's cosine and sine: (T, P, 7) particles
        self._trig = fast_predict and type(motion_model).predict is CoordinatedTurnModel.predict
        self._particles = np.zeros((0, p, TRIG_DIM if self._trig else STATE_DIM))
        self._particles_view: np.ndarray | None = None
        """The first rows of a buffer with spare rows when ``_particles`` is that view (new tracks
        are written after them, deletions move the kept rows up, the prediction writes in place:
        no (T, P, 7) copy per scan, per new track or per deletion; session 12)."""
        self._own_predict = type(motion_model).predict_fast is CoordinatedTurnModel.predict_fast
        self._weights = np.zeros((0, p))
        self._means: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        """(particles, weights, pos, vel) the means ``step`` last computed, of those particle
        arrays: ``state_estimates`` returns them while the arrays are the same objects."""
        self._ids = np.zeros(0, dtype=np.int64)
        self._t_start = np.zeros(0)
        self._t_last_update = np.zeros(0)
        self._t_last_step = np.zeros(0)
        self._n_scans = np.zeros(0, dtype=np.int64)
        self._n_steps = np.zeros(0, dtype=np.int64)
        self._p = np.zeros(0)
        self._p_max = np.zeros(0)
        self._p_seen = np.zeros(0)  # P after each track's last update (HMMPersistency.verdict)
        self._low_since = np.zeros(0)
        self._lost = np.zeros(0, dtype=bool)  # established tracks missed too long, kept to be revived
        self._max_speed = np.zeros(0)
        self._extent = np.zeros(0)
        self._small_since = np.zeros(0)  # stamp since which a track's measurements are fragments (withhold_ratio)
        self._run_extent = np.zeros(0)  # ... and its extent then
        # measured centroids (odom) at updates, one slot per window / (slots - 2) at most
        self._hist_xy = np.zeros((0, _HISTORY_SLOTS, 2))
        self._hist_t = np.zeros((0, _HISTORY_SLOTS))
        self._first_xy = np.zeros((0, 2))  # the first measured centroid (odom) of each track
        self._travel = np.zeros(0)  # the farthest an updating centroid lay from it (travel_min_m)
        self._finished: list[TrackSummary] = []
        self._n_popped = 0
        self.last_observed: tuple | None = None
        """The last step's observations as arrays, for the front end (``FrontEnd._track_rows``):
        (the list ``step`` returned, their track ids (n,) int64, their segments' indices (n,) into
        the batch, the batch of measurements (``SegmentBatch``), the pose every one carries); so
        no observation is read back field by field (session 21)."""

    @classmethod
    def from_config(cls, cfg, persistency_cfg, transition_matrix: np.ndarray | None = None) -> Tracker:
        """Defaults from a ``TrackerConfig`` and ``PersistencyConfig``; ``transition_matrix``
        (2, 2) from the design profile (the placeholder default when None)."""
        motion = CoordinatedTurnModel(cfg.accel_sigma_mps2, cfg.turn_accel_sigma_radps2,
                                      cfg.position_sigma_mps, cfg.max_speed_mps, cfg.max_turn_rate_radps)
        assoc = (TrackSigmaJPDA if cfg.centroid_noise else SampleJPDA)(
            cfg.p_detection, cfg.clutter_density_per_m2, cfg.measurement_sigma_m, cfg.gate_m, cfg.gate_spread_factor,
            cfg.max_events, cfg.ess_fraction)
        noise = CentroidJitter(cfg.centroid_noise_window_s, cfg.centroid_noise_min_samples, cfg.centroid_noise_gain,
                               cfg.centroid_noise_floor_m, cfg.measurement_sigma_m,
                               cfg.centroid_noise_extent_gain, cfg.centroid_noise_min_speed_mps) if cfg.centroid_noise else None
        init = DynamicSegmentInitiator(cfg.n_particles, cfg.init_p_dynamic, cfg.init_min_points,
                                       cfg.init_exclusion_m, cfg.init_explained_beta,
                                       cfg.init_position_sigma_m, cfg.init_speed_slow_mps,
                                       cfg.init_speed_max_mps, cfg.init_centre_exclusion_m,
                                       cfg.init_centre_max_extent_m, cfg.init_centre_max_cos,
                                       cfg.init_centre_dir_min_speed_mps)
        deleter = PersistencyDeleter(
            max_missed_s=cfg.max_missed_s, p_delete=cfg.delete_p_persistent,
            min_age_s=cfg.delete_min_age_s or persistency_cfg.min_age_s,
            min_age_static_s=cfg.delete_min_age_static_s or cfg.delete_min_age_s or persistency_cfg.min_age_s,
            min_age_max_extent_m=cfg.delete_min_age_max_extent_m,
            max_unpersistent_s=cfg.max_unpersistent_s, duplicate_m=cfg.duplicate_m,
            duplicate_speed_mps=cfg.duplicate_speed_mps, static_speed_mps=cfg.static_speed_mps,
            max_unpersistent_moving_s=cfg.max_unpersistent_moving_s, shadow_m=cfg.shadow_m,
            duplicate_abreast_m=cfg.duplicate_abreast_m, duplicate_abreast_max_cos=cfg.duplicate_abreast_max_cos,
            duplicate_abreast_min_speed_mps=cfg.duplicate_abreast_min_speed_mps)
        hmm = HMMPersistency.from_config(persistency_cfg, transition_matrix)
        chains = MotionChains(cfg.chain_window_s, cfg.chain_min_displacement_m, cfg.chain_line_tol_m,
                              cfg.chain_min_fill, cfg.chain_vacated_m, cfg.chain_max_radius_m,
                              large_max_radius_m=cfg.chain_large_max_radius_m,
                              outline_min_vacated=cfg.chain_outline_min_vacated)
        # by keyword: the options are many and of the same types, a shifted one would go unnoticed
        options = ("assoc_min_beta", "redetect_p_dynamic", "group_m", "random_state", "redetect_min_speed_mps",
                   "redetect_kth", "redetect_kth_p_dynamic", "redetect_displacement_m", "redetect_window_s",
                   "redetect_max_radius_m", "split_margin_m", "split_min_scans", "redetect_vacated_m",
                   "group_lag", "group_lag_m", "init_rule_dynamic", "peel_m", "peel_max_extent_m",
                   "peel_max_speed_mps", "peel_min_points", "revive_s", "revive_gate_m", "revive_gate_mps",
                   "chain_redetect_all", "chain_min_p_dynamic", "chain_large_min_p_dynamic",
                   "withhold_ratio", "withhold_min_extent_m", "withhold_after_s", "fast_predict",
                   "pair_span_m", "pair_max_span_m", "pair_min_sep_m", "pair_part_max_span_m", "pair_claim_m",
                   "pair_exclusion_m", "pair_grace_s", "pair_min_gap_m", "pair_max_extent_m",
                   "pair_inherit_persistency", "pair_inherit_min_redetected", "pair_parent_m", "pair_max_cos",
                   "pair_dir_min_speed_mps", "centre_inherit", "chain_speed_min_span_s", "centre_heir_min_age_s",
                   "centre_heir_walkers", "travel_min_m", "travel_min_age_s", "centre_inherit_with_pairs")
        backfill = PreBirthBackfill(cfg.backfill_s, cfg.backfill_fit_s, cfg.backfill_gate_m,
                                    cfg.backfill_max_missed) if cfg.backfill_s > 0 else None
        handover = IdentityHandover(cfg.handover_s, cfg.handover_gate_m, cfg.handover_gate_mps, cfg.handover_fit_skip_s,
                                    moving_window_s=cfg.handover_moving_s or None) if cfg.handover_s > 0 else None
        return cls(motion, assoc, init, deleter, hmm, chains=chains, centroid_noise=noise, backfill=backfill,
                   handover=handover, **{k: getattr(cfg, k) for k in options})

    # --- state views -------------------------------------------------------------------------
    @property
    def n_tracks(self) -> int:
        return int(self._ids.size)

    @property
    def track_ids(self) -> np.ndarray:
        return self._ids.copy()

    def state_estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, 2) mean positions and (T, 2) mean velocities of the live tracks, odom frame
        (read-only after a step: the means the step computed, kept so that the front end does not
        compute them again)."""
        m = self._means
        if m is not None and m[0] is self._particles and m[1] is self._weights:
            return m[2], m[3]
        return weighted_mean_state(self._particles, self._weights)

    def _keep_means(self, pos: np.ndarray, vel: np.ndarray, revived_rows: np.ndarray) -> None:
        """Keep the end-of-step means for ``state_estimates``: ``pos``, ``vel`` of the tracks'
        first rows (computed after the association, deletions applied), with the revived rows and
        the new tracks' rows computed here (per row, so the values are those of a full
        ``weighted_mean_state`` bit for bit)."""
        n = self.n_tracks
        if pos.shape[0] == n and revived_rows.size == 0:  # no new or revived track (most scans)
            fresh = None
        else:
            fresh = np.zeros(n, dtype=bool)
            fresh[pos.shape[0]:] = True
            fresh[revived_rows] = True
        if fresh is not None and np.count_nonzero(fresh):
            pos = np.concatenate([pos, np.empty((n - pos.shape[0], 2))])
            vel = np.concatenate([vel, np.empty((n - vel.shape[0], 2))])
            pos[fresh], vel[fresh] = weighted_mean_state(self._particles[fresh], self._weights[fresh])
        pos.flags.writeable = False
        vel.flags.writeable = False
        self._means = (self._particles, self._weights, pos, vel)

    @property
    def tracks(self) -> list[TrackSummary]:
        """Summaries of the live tracks (as they would be if they ended now)."""
        return [self._summary(i) for i in range(self.n_tracks)]

    def finished_tracks(self, include_live: bool = False) -> list[TrackSummary]:
        """Summaries of the ended tracks (and of the live ones with ``include_live``), by id."""
        out = list(self._finished) + (self.tracks if include_live else [])
        return sorted(out, key=lambda s: s.track_id)

    def pop_finished(self) -> list[TrackSummary]:
        """The tracks that ended since the last call, in the order they ended (a streaming
        consumer's view; ``finished_tracks`` still lists every ended track)."""
        out = self._finished[self._n_popped:]
        self._n_popped = len(self._finished)
        return out

    def finish(self) -> list[TrackSummary]:
        """End every live track (end of log); returns all summaries by id."""
        self._finishing = True  # the end of the log: nothing continues these
        self._remove(np.ones(self.n_tracks, dtype=bool))
        self._finishing = False
        return self.finished_tracks()

    @property
    def handovers(self) -> dict[int, int]:
        """New track id -> the id of the ended track it continues (its first piece's), decided when
        the new track became established (``TrackerConfig.handover_s``; empty when off)."""
        return {} if self.handover is None else dict(self.handover.continued)

    def _note_departed(self, rows: np.ndarray, summaries: list[TrackSummary]) -> None:
        """Tell the hand-over the persistent tracks that end (``rows``, their ``summaries``): their
        last measured centroid and the velocity fitted to their chain's samples (odom); without
        chains the mean and no velocity."""
        rows = rows[[s.persistent for s in summaries]] if rows.size else rows
        if not rows.size:  # (a persistent verdict only: the id's rows all count once it is continued)
            return
        xy, v = np.full((rows.size, 2), np.nan), np.zeros((rows.size, 2))
        ch = self.chains
        for k, i in enumerate(rows.tolist()):
            c = np.flatnonzero(ch.owner == self._ids[i]) if self.chain_redetect_all else _NO_ROWS
            if c.size and np.isfinite(ch.t[c[-1]]).any():
                t, cxy = ch.t[c[-1]], ch.xy[c[-1]]
                xy[k] = cxy[int(np.nanargmax(t))]
                v[k] = self.handover.velocity(t, cxy, float(self._t_last_update[i]))
        lack = np.isnan(xy[:, 0])
        if lack.any():  # no chain: the track's mean (computed only then)
            xy[lack] = weighted_mean_state(self._particles[rows[lack]], self._weights[rows[lack]])[0]
        self.handover.departed(float(self._last_stamp_s), self._ids[rows], self._t_last_update[rows], xy, v)

    def _summary(self, i: int) -> TrackSummary:
        steps = int(self._n_steps[i])
        pers, persistent = self.persistency.verdict(  # PERS hook: HMMPersistency.verdict decides
            self._t_last_step[i] - self._t_start[i], self._t_last_update[i] - self._t_start[i], self._n_scans[i],
            self._p_max[i], self._p[i], self._p_seen[i])
        if (persistent and self.travel_min_m > 0 and self._travel[i] < self.travel_min_m
                and self._t_last_update[i] - self._t_start[i] >= self.travel_min_age_s):
            persistent = False  # it never left its birth place: scenery (TrackerConfig.travel_min_m)
        return TrackSummary(int(self._ids[i]), float(self._t_start[i]), float(self._t_last_update[i]),
                            int(self._n_scans[i]), steps, pers, persistent, float(self._max_speed[i]))

    def _remove(self, mask: np.ndarray) -> None:
        rows = np.flatnonzero(mask)
        summaries = [self._summary(i) for i in rows.tolist()]
        if self.handover is not None and not self._finishing:
            self._note_departed(rows, summaries)
        self._finished.extend(summaries)
        keep = ~mask
        cur = self._particles
        if cur is self._particles_view and cur.base is not None:  # the kept rows moved up in the buffer itself
            n_keep = int(np.count_nonzero(keep))
            if n_keep < cur.shape[0]:
                _compact_rows_kernel(cur.reshape(cur.shape[0], -1), keep)
                self._particles = self._particles_view = self._particles_view.base[:n_keep]
        else:
            self._particles = self._particles[keep]
        for name in ("_weights", "_ids", "_t_start", "_t_last_update", "_t_last_step",
                     "_n_scans", "_n_steps", "_p", "_p_max", "_p_seen", "_low_since", "_max_speed", "_extent",
                     "_hist_xy", "_hist_t", "_lost", "_small_since", "_run_extent", "_first_xy", "_travel"):
            setattr(self, name, getattr(self, name)[keep])
        if self.chain_redetect_all:
            self.chains.release(self._ids)

    # --- the scan step -----------------------------------------------------------------------
    def step(self, stamp_s: float, segments: list[Segment] | SegmentBatch,
             odom_T_base: Pose2D) -> list[TrackObservation]:
        """Advance to ``stamp_s`` with this scan's segments (points in base_link) and the ego
        pose; returns one TrackObservation per track updated by a segment (new tracks too).
        Neighbouring segments are first merged into measurements (:func:`group_segments`);
        an observation's ``segment`` is the measurement that updated the track."""
        stamp_s = float(stamp_s)
        self._means = None
        if self._last_stamp_s is not None and stamp_s < self._last_stamp_s:
            logger.warning("stamp %.6f before previous %.6f: treated as repeated", stamp_s, self._last_stamp_s)
        dt = 0.0 if self._last_stamp_s is None else max(0.0, stamp_s - self._last_stamp_s)
        self._last_stamp_s = max(stamp_s, self._last_stamp_s or stamp_s)

        if self.chain_redetect_all:
            self.chains.tick(dt)
        # 1. drop tracks unobserved too long (before they could jump after a gap)
        if self._ids.size and (type(self.deleter).missed is not PersistencyDeleter.missed  # else: rule (a) for
                               or _oldest_missed_kernel(self._t_last_update, stamp_s,  # the oldest
                                                        float(self.deleter.max_missed_s))):
            missed = self.deleter.missed(stamp_s, self._t_last_update)
            if self.revive_s > 0 and missed.any():
                # an established track missed too long is lost, not ended, for revive_s more
                established = self._p_max >= self.persistency.threshold
                self._lost |= missed & established
                missed &= ~established | (stamp_s - self._t_last_update > self.deleter.max_missed_s + self.revive_s)
            if missed.any():
                self._remove(missed)

        if not isinstance(segments, SegmentBatch):
            segments = SegmentBatch.from_segments(list(segments), stamp_s)
        batch = group_batch(segments, self.group_m, self.group_lag, self.group_lag_m)  # non-empty segments only
        peeled = None
        if self._ids.size:  # 2. predict (before the split, which needs the predicted means)
            if self._trig and self._particles is self._particles_view and self._own_predict:
                self.motion_model.predict_fast(self._particles, dt, self._noise_state, out=self._particles)
            elif self._trig:
                self._particles = self.motion_model.predict_fast(self._particles, dt, self._noise_state)
            else:
                self._particles = self.motion_model.predict(self._particles, dt, self._rng)
            if self.peel_m > 0 and len(batch):
                est = (self._n_scans >= self.split_min_scans) & ~self._lost
                pos, vel = self.state_estimates()
                batch, peeled = peel_claimed(batch, self._inverse_of(odom_T_base).apply(pos[est]),
                                             self._small(vel)[est], self.peel_m, self.split_margin_m,
                                             self.peel_min_points)
            elif self.split_margin_m > 0 and len(batch):
                est = (self._n_scans >= self.split_min_scans) & ~self._lost
                pos, _ = self.state_estimates()
                batch = split_claimed(batch, self._inverse_of(odom_T_base).apply(pos[est]), self.split_margin_m)
            if self._pairs_on and len(batch):
                pos, vel = self.state_estimates()
                act = ~self._lost
                ok = ((self._n_scans >= self.split_min_scans) & self._small(vel)
                      & (self._max_speed <= self.peel_max_speed_mps))  # a bike's track was fast once
                inv = self._inverse_of(odom_T_base)
                vel_b = None
                if self.pair_max_cos < 1.0:  # the velocities rotated into base_link
                    c, s = np.cos(inv.yaw_rad), np.sin(inv.yaw_rad)
                    v = vel[act]
                    vel_b = np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])
                batch, peeled = split_pairs(batch, inv.apply(pos[act]), ok[act], self.pair_claim_m,
                                            self.pair_span_m, self.pair_max_span_m, self.pair_min_sep_m,
                                            self.pair_part_max_span_m, self.peel_min_points, self.pair_min_gap_m,
                                            vel_b, self.pair_max_cos, self.pair_dir_min_speed_mps)
                if not peeled.any():  # nothing cut (most scans): the initiator's compiled rules, same verdicts
                    peeled = None
        m = len(batch)
        pts = batch.points_base_m
        centroids, mean_pdyn, radius, dynamic, counts = (self._segment_values if self._compiled
                                                         else self._segment_values_reference)(batch, odom_T_base)

        observations: list[TrackObservation] = []
        parts = []  # (track ids, segment indices into batch) of the observations, in their order
        means = None  # the tracks' means after the association (pos, vel), for _keep_means
        revived_rows = _NO_ROWS
        t = self._ids.size
        if not t:
            beta_sum = np.zeros(m)
            taken = np.zeros(m, dtype=bool)  # segments that updated a track
            kept_updated = np.zeros(0, dtype=bool)
        else:
            # 3. associate
            if self.centroid_noise is not None:  # each track's own sigma (tracking/centroid_noise.py)
                sig = self.centroid_noise.sigma(stamp_s, self._ids, self._extent)
                # count_nonzero, not .any(): its Python-level wrapper costs ~1 us a call, every scan
                self.associator.sigma_rows = sig[~self._lost] if np.count_nonzero(self._lost) else sig
            beta = self._associate(centroids)
            # 4. the most probable segment per track
            travel_done = self._compiled and self.travel_min_m > 0 and m > 0  # with the best segments (session 22)
            beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best, chain_test = (
                self._best_segments(beta, dynamic, mean_pdyn, centroids, radius, travel_done) if self._compiled
                else self._best_segments_reference(beta, dynamic, mean_pdyn, centroids, radius))
            kept_updated = updated
            if self.travel_min_m > 0 and m and not travel_done:
                if self._compiled:  # one call: the same values (session 21)
                    _travel_kernel(updated, z, self._first_xy, self._travel)
                else:
                    k = updated.nonzero()[0]
                    self._travel[k] = np.maximum(self._travel[k], np.hypot(*(z[k] - self._first_xy[k]).T))
            emit = updated  # the tracks that report this scan
            if m and self.withhold_ratio > 0:
                emit = updated & ~withheld_fragments(updated, best, dynamic, radius_best, self._extent,
                                                     self._small_since, self._run_extent, stamp_s,
                                                     self.withhold_ratio, self.withhold_min_extent_m,
                                                     self.withhold_after_s)
            if m and self.redetect_displacement_m > 0:
                disp, ref = self._displacement(stamp_s, z)
                moved = updated & (disp >= self.redetect_displacement_m) & (radius_best <= self.redetect_max_radius_m)
                if self.redetect_vacated_m > 0 and moved.any():
                    k = np.flatnonzero(moved)
                    moved[k] = vacated(self._inverse_of(odom_T_base).apply(ref[k]), pts, self.redetect_vacated_m)
                redetected |= moved
                chain_test &= ~moved
                self._record(stamp_s, z, updated)
            gate_speed = speed  # the speed Y's speed part and the deleter read (the particles' in a scan without segments)
            if m and self.chain_redetect_all:
                one_call = self.chain_speed_min_span_s > 0 and self._compiled and self._chain_tests_one_call
                fused = None
                if one_call:  # the chains' follow, speed gate and motion test in one call (session 22)
                    fused = self.chains.follow_gate_moving(
                        stamp_s, self._ids, updated, z, radius_best, self.chain_speed_min_span_s, speed, redetected,
                        mean_pdyn, best, self.redetect_min_speed_mps, self.chain_min_p_dynamic, chain_test, pts,
                        self._inverse_of(odom_T_base))
                if fused is not None:
                    rows, fused = fused
                else:
                    rows = self.chains.follow(stamp_s, self._ids, updated, z, radius_best)
                    if one_call:  # (the follow's general path taken) the gate and the motion test in one call
                        fused = self.chains.speed_gate_moving(
                            rows, self.chain_speed_min_span_s, speed, radius_best, updated, redetected, mean_pdyn,
                            best, self.redetect_min_speed_mps, self.chain_min_p_dynamic, chain_test, stamp_s, pts,
                            self._inverse_of(odom_T_base))
                if fused is not None:  # the same values as below
                    gate_speed = fused
                elif self.chain_speed_min_span_s > 0 and self._compiled:  # one call, the same values as below
                    gate_speed = self.chains.speed_gate(rows, self.chain_speed_min_span_s, speed, radius_best, updated,
                                                        redetected, mean_pdyn, best, self.redetect_min_speed_mps,
                                                        self.chain_min_p_dynamic, chain_test)
                elif self.chain_speed_min_span_s > 0:  # the larger of the particles' and the chain's line speed
                    gate_speed = np.maximum(speed, self.chains.line_speed(rows, self.chain_speed_min_span_s))
                    chain_test |= ((radius_best <= self.chains.max_radius_m) & updated & ~redetected
                                   & (gate_speed >= self.redetect_min_speed_mps)
                                   & (mean_pdyn[best] >= self.chain_min_p_dynamic))
                if fused is None and self.chains.large:  # car-sized measurements move by their outline, own P floor
                    self.chains.keep_outlines(stamp_s, np.where(updated, rows, -1), pts, batch.bounds, best,
                                              odom_T_base)
                    chain_test = (self._large_chain_test if self._compiled else self._large_chain_test_reference)(
                        radius_best, updated, redetected, speed, mean_pdyn, best, chain_test)
                # the test only where it can change Y: not yet Redetected, fast enough
                k = chain_test.nonzero()[0] if fused is None else _NO_ROWS
                if k.size:
                    k = k[rows[k] >= 0]
                    redetected[k[self.chains.moving(stamp_s, rows[k], pts, self._inverse_of(odom_T_base))]] = True
            one_call = self._compiled and type(self.persistency).update is HMMPersistency.update
            cn = self.centroid_noise
            observe = None  # the centroids the tracks report: recorded in the HMM step's call (session 22)
            if cn is not None and one_call and type(cn).observe is CentroidJitter.observe and emit.dtype == np.bool_:
                observe = (emit, z)
            elif cn is not None:
                cn.observe(stamp_s, self._ids, emit, z)
            # 5. HMM, all tracks at once (Y's speed part first)
            if one_call:  # p_seen in the call
                est, extent3, small = self._hmm_step(stamp_s, m > 0, updated, radius_best, speed, redetected,
                                                     None if gate_speed is speed else gate_speed, self._p_seen,
                                                     observe)
            else:
                est, extent3, small = (self._hmm_step if self._compiled else self._hmm_step_reference)(
                    stamp_s, m > 0, updated, radius_best, speed, redetected,
                    None if gate_speed is speed else gate_speed)
                np.copyto(self._p_seen, self._p, where=updated)  # self._p_seen[updated] = self._p[updated], one call
            if self._pair_heirs:
                self._settle_heirs(stamp_s, updated, redetected, est, pos)
            if self.handover is not None:
                self.handover.settle(self._ids, est, self._t_start, self._first_xy)
            k_e = emit.nonzero()[0]
            rows_e = k_e.tolist()
            if rows_e:  # Python scalars (tolist), as int() / float() / bool() each
                observations = batch.observations(rows_e, best.tolist(), stamp_s, self._ids.tolist(), odom_T_base,
                                                  speed.tolist(), redetected.tolist(), self._p.tolist())
                parts.append((self._ids[k_e], best[k_e]))
            # 6. delete
            exempt = self._lost
            if self._pair_born:  # tracks started on a cut run: not duplicates for pair_grace_s
                self._pair_born = {k: v for k, v in self._pair_born.items() if stamp_s - v < self.pair_grace_s}
                if self._pair_born:
                    exempt = self._lost | np.isin(self._ids, np.fromiter(self._pair_born, dtype=np.int64))
            gone = (self.deleter.rules if self._compiled else self.deleter.rules_reference)(
                stamp_s, self._t_start, self._p, est, self._low_since, gate_speed, self._extent, pos, vel, exempt)
            if np.count_nonzero(gone):
                self._remove(gone)
                keep = ~gone
                pos = pos[keep]  # the kept tracks' means (rows are independent)
                vel = vel[keep]
                kept_updated = updated[keep]
                extent3 = extent3[keep]
                small = small[keep]
            means = (pos, vel)

        # 7. initiate
        if m:
            if not t:
                pos, vel = np.zeros((0, 2)), np.zeros((0, 2))
                means = (pos, vel)
                extent3, small = np.zeros(0), np.zeros(0, dtype=bool)
            points_m = _Blocks(pts, batch.bounds, odom_T_base)
            lost = np.count_nonzero(self._lost)
            act = ~self._lost if lost else slice(None)  # lost tracks neither explain nor exclude segments
            new = self.initiator.select(centroids, mean_pdyn, counts, beta_sum, pos[act], extent3[act], points_m,
                                        dynamic if self.init_rule_dynamic else None, taken, kept_updated[act],
                                        peeled, small[act], self.peel_m if self.peel_m > 0 else self.pair_exclusion_m,
                                        vel[act] if getattr(self.initiator, "centre_max_cos", 1.0) < 1.0 else None)
            if new.size and np.count_nonzero(self._lost):
                new, revived = self._revive(stamp_s, new, centroids, pos)
                revived_rows = np.array([i for i, _ in revived], dtype=np.int64)
                if revived:
                    parts.append((self._ids[revived_rows], np.array([j for _, j in revived], dtype=np.int64)))
                for i, j in revived:
                    observations.append(TrackObservation(
                        stamp_s=stamp_s, track_id=int(self._ids[i]), segment=batch.segment(int(j)),
                        odom_T_base=odom_T_base, speed_mps=float(np.hypot(*vel[i])), redetected=True,
                        persistency=float(self._p[i])))
            if new.size:
                parents = None
                if peeled is not None and self._pairs_on and self.pair_inherit_persistency and pos.shape[0]:
                    parents = self._pair_parents(new, peeled, centroids, pos, small)
                centre_parents = None
                if self._centre_heirs_on and pos.shape[0]:
                    centre_parents = self._centre_parents(new, centroids, pos, kept_updated)
                if centre_parents is not None and peeled is not None and self._pairs_on:  # cut runs keep theirs
                    centre_parents[peeled[new]] = -1
                    if parents is not None:
                        centre_parents = np.where(peeled[new], parents, centre_parents)
                    parents = centre_parents if (centre_parents >= 0).any() else None
                elif centre_parents is not None:
                    parents = centre_parents
                observations.extend(self._initiate(stamp_s, new, centroids, batch, odom_T_base, parents))
                parts.append((self._ids[-new.size:], new))
                if self.pair_grace_s > 0 and peeled is not None and self._pairs_on:
                    for tid in self._ids[-new.size:][peeled[new]].tolist():
                        self._pair_born[int(tid)] = stamp_s
                if self.pair_grace_s > 0 and centre_parents is not None:
                    for tid in self._ids[-new.size:][centre_parents >= 0].tolist():
                        self._pair_born[int(tid)] = stamp_s
                if self.centroid_noise is not None:
                    self.centroid_noise.observe(stamp_s, self._ids[-new.size:], np.ones(new.size, bool), centroids[new])
                self._extent[-new.size:] = radius[new]
        if means is not None:
            self._keep_means(means[0], means[1], revived_rows)
        if len(parts) == 1:
            ids_o, seg_o = parts[0]
        elif parts:
            ids_o = np.concatenate([q[0] for q in parts])
            seg_o = np.concatenate([q[1] for q in parts])
        else:
            ids_o = seg_o = _NO_ROWS
        self.last_observed = (observations, ids_o, seg_o, batch, odom_T_base)
        if self.backfill is not None:
            self.last_backfilled = self.backfill.push(stamp_s, batch, odom_T_base, centroids, ids_o, seg_o)
        return observations

    def _pose_cs(self, pose: Pose2D) -> tuple:
        """``(np.cos(pose.yaw_rad), np.sin(pose.yaw_rad))``, kept for the last pose asked (a frozen
        record: the same object, the same values): the measurements' values and the pose's inverse
        of a scan take them once (session 20)."""
        last = self._last_pose_cs
        if last is None or last[0] is not pose:
            last = self._last_pose_cs = (pose, np.cos(pose.yaw_rad), np.sin(pose.yaw_rad), None)
        return last[1], last[2]

    def _inverse_of(self, pose: Pose2D) -> Pose2D:
        """``pose.inverse()``, the same values (its arithmetic on :meth:`_pose_cs`' cosine and sine),
        made once per pose (the chains' test asks for it every scan)."""
        c, s = self._pose_cs(pose)
        last = self._last_pose_cs
        if last[3] is None:
            last = self._last_pose_cs = (pose, c, s, Pose2D(-c * pose.x_m - s * pose.y_m, s * pose.x_m - c * pose.y_m,
                                                           -pose.yaw_rad))
        return last[3]

    # --- the step's phases: compiled, and the numpy reference (``_compiled = False``) ------------
    def _segment_values(self, batch: SegmentBatch, odom_T_base: Pose2D
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per measurement: centroid (odom), mean P(dynamic), radius, the dynamic rule, the count
        (one compiled call, ``_scan_stats_kernel``)."""
        c, s = self._pose_cs(odom_T_base)  # as Pose2D.apply
        return _scan_stats_kernel(batch.points_base_m, batch.p_dynamic, batch.bounds, float(c), float(s),
                                  float(odom_T_base.x_m), float(odom_T_base.y_m), float(self.redetect_p_dynamic),
                                  self.redetect_kth_p_dynamic < 1.0, int(self.redetect_kth),
                                  float(self.redetect_kth_p_dynamic))

    def _segment_values_reference(self, batch: SegmentBatch, odom_T_base: Pose2D
                                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_segment_values` as the step computed them before session 9."""
        if len(batch):
            # centroids, mean P(dynamic), radius (farthest return from the centroid) per segment
            centroids_base, mean_pdyn, radius = segment_stats(batch.points_base_m, batch.p_dynamic, batch.bounds)
            centroids = odom_T_base.apply(centroids_base)
            dynamic = mean_pdyn >= self.redetect_p_dynamic
            if self.redetect_kth_p_dynamic < 1.0:
                dynamic |= kth_largest_at_least(batch.p_dynamic, batch.bounds, self.redetect_kth,
                                                self.redetect_kth_p_dynamic)
            return centroids, mean_pdyn, radius, dynamic, batch.counts
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool), batch.counts

    def _best_segments(self, beta: np.ndarray, dynamic: np.ndarray, mean_pdyn: np.ndarray, centroids: np.ndarray,
                       radius: np.ndarray, travel: bool = False) -> tuple:
        """From the betas: (beta_sum (M,), best (T,), updated (T,), taken (M,), pos (T, 2), vel
        (T, 2), speed (T,), Y's dynamic part (T,), the best segments' centroids (T, 2) and radii
        (T,), the tracks the chains' test may make Redetected (T,)); one compiled call
        (``_best_segments_kernel``'s values, into arrays made here: ``_best_segments_into``).
        ``travel``: the updated tracks' travel (``travel_min_m``) in the same call
        (``_best_segments_travel_into``, session 22)."""
        t, m = beta.shape
        e = np.empty
        out = (e(m), e(t, dtype=np.int64), e(t, dtype=np.bool_), e(m, dtype=np.bool_), e((t, 2)), e((t, 2)), e(t),
               e(t, dtype=np.bool_), e((t, 2)), e(t), e(t, dtype=np.bool_))
        args = (np.ascontiguousarray(beta), self._particles, self._weights, dynamic, mean_pdyn, centroids, radius,
                float(self.assoc_min_beta), float(self.redetect_min_speed_mps), float(self.chain_min_p_dynamic), *out)
        if travel:
            _best_segments_travel_into(*args, self._first_xy, self._travel)
        else:
            _best_segments_into(*args)
        return out

    def _best_segments_reference(self, beta: np.ndarray, dynamic: np.ndarray, mean_pdyn: np.ndarray,
                                 centroids: np.ndarray, radius: np.ndarray) -> tuple:
        """:meth:`_best_segments` as the step computed them before session 9."""
        t, m = beta.shape
        beta_sum = beta.sum(axis=0)
        taken = np.zeros(m, dtype=bool)
        if m:
            best = np.argmax(beta, axis=1)
            best_beta = beta[np.arange(t), best]
        else:
            best = np.zeros(t, dtype=np.int64)
            best_beta = np.zeros(t)
        updated = best_beta >= self.assoc_min_beta
        if m:
            taken[best[updated]] = True
        pos, vel = weighted_mean_state(self._particles, self._weights)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        redetected = updated & (dynamic[best] if m else False)
        z, radius_best = (centroids[best], radius[best]) if m else (np.zeros((t, 2)), np.zeros(t))
        chain_test = (updated & ~redetected & (speed >= self.redetect_min_speed_mps)
                      & ((mean_pdyn[best] >= self.chain_min_p_dynamic) if m else False))
        return beta_sum, best, updated, taken, pos, vel, speed, redetected, z, radius_best, chain_test

    def _large_chain_test(self, radius_best: np.ndarray, updated: np.ndarray, redetected: np.ndarray,
                          speed: np.ndarray, mean_pdyn: np.ndarray, best: np.ndarray,
                          chain_test: np.ndarray) -> np.ndarray:
        """The chains' test of the tracks updated by car-sized measurements (radius above the
        chains' ``max_radius_m``), with their own P floor: ``chain_test`` (T,) rewritten in place
        there (one compiled call, ``_large_chain_test_kernel``; session 12)."""
        _large_chain_test_kernel(radius_best, updated, redetected, speed, mean_pdyn, best,
                                 float(self.chains.max_radius_m), float(self.redetect_min_speed_mps),
                                 float(self.chain_large_min_p_dynamic), chain_test)
        return chain_test

    def _large_chain_test_reference(self, radius_best: np.ndarray, updated: np.ndarray, redetected: np.ndarray,
                                    speed: np.ndarray, mean_pdyn: np.ndarray, best: np.ndarray,
                                    chain_test: np.ndarray) -> np.ndarray:
        """:meth:`_large_chain_test` as the step computed it before session 12 (a new array)."""
        return np.where(radius_best > self.chains.max_radius_m,
                        updated & ~redetected & (speed >= self.redetect_min_speed_mps)
                        & (mean_pdyn[best] >= self.chain_large_min_p_dynamic), chain_test)

    def _hmm_step(self, stamp_s: float, has_m: bool, updated: np.ndarray, radius_best: np.ndarray,
                  speed: np.ndarray, redetected: np.ndarray, y_speed: np.ndarray | None = None,
                  p_seen: np.ndarray | None = None,
                  observe: tuple | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Y's speed part (``redetected`` in place), the HMM update of every track (``self._p``),
        the bookkeeping after it; returns (established (T,), extent capped at 3 m (T,), small
        (T,), :meth:`_small`). One compiled call (``_hmm_step_kernel``) for the shipped
        collaborators; others through their methods (:meth:`_hmm_step_reference`). ``y_speed``:
        the speed Y's speed part reads when not ``speed`` (``chain_speed_min_span_s``). ``p_seen``
        (shipped collaborators only): the updated tracks' new P copied into it, and Y's speed part
        on ``y_speed``, in the same call (``_hmm_step_seen_into``, session 22); ``observe`` (with
        ``p_seen``): (emit (T,) bool, the reported centroids (T, 2)) for ``CentroidJitter.observe``,
        recorded first in that call too (``_observe_hmm_step_into``)."""
        hmm = self.persistency
        if type(hmm).update is not HMMPersistency.update:
            if p_seen is not None:
                raise ValueError("Tracker._hmm_step: p_seen needs the shipped HMMPersistency")
            return self._hmm_step_reference(stamp_s, has_m, updated, radius_best, speed, redetected, y_speed)
        if p_seen is not None:
            t = self._p.shape[0]
            e = np.empty
            p_new, est, extent3, small = e(t), e(t, dtype=np.bool_), e(t), e(t, dtype=np.bool_)
            args = (stamp_s, float(self.redetect_min_speed_mps), _NO_F8 if y_speed is None else y_speed,
                    hmm.transition_matrix, hmm.observation_model, float(hmm.min_age_s), float(self.deleter.p_delete),
                    float(hmm.threshold), has_m, updated, radius_best, speed, redetected, self._p, self._t_start,
                    self._n_steps, self._t_last_step, self._p_max, self._low_since, self._t_last_update,
                    self._n_scans, self._extent, self._max_speed, float(self._small_extent_m),
                    float(self.peel_max_speed_mps), p_new, est, extent3, small, p_seen)
            if observe is None:
                _hmm_step_seen_into(*args)
            else:
                emit, z = observe
                cn = self.centroid_noise
                known, c_t, c_xy, c_head, c_stamp = cn.observe_state(stamp_s)
                if not _observe_hmm_step_into(known, c_t, c_xy, c_head, self._ids, emit, c_stamp,
                                              np.ascontiguousarray(z, dtype=np.float64), *args):
                    cn.observe(stamp_s, self._ids, emit, z)  # (nothing recorded: an id without a row yet)
            self._p = p_new
            return est, extent3, small
        min_speed = float(self.redetect_min_speed_mps)
        if y_speed is not None:  # Y's speed part here, the kernel's passes every track
            redetected &= y_speed >= min_speed
            min_speed = -np.inf
        t = self._p.shape[0]
        e = np.empty
        p_new, est, extent3, small = e(t), e(t, dtype=np.bool_), e(t), e(t, dtype=np.bool_)
        _hmm_step_into(
            stamp_s, min_speed, hmm.transition_matrix, hmm.observation_model,
            float(hmm.min_age_s), float(self.deleter.p_delete), float(hmm.threshold), has_m, updated, radius_best,
            speed, redetected, self._p, self._t_start, self._n_steps, self._t_last_step, self._p_max,
            self._low_since, self._t_last_update, self._n_scans, self._extent, self._max_speed,
            float(self._small_extent_m), float(self.peel_max_speed_mps), p_new, est, extent3, small)
        self._p = p_new
        return est, extent3, small

    def _hmm_step_reference(self, stamp_s: float, has_m: bool, updated: np.ndarray, radius_best: np.ndarray,
                            speed: np.ndarray, redetected: np.ndarray,
                            y_speed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_hmm_step` as the step computed it before session 9."""
        redetected &= (speed if y_speed is None else y_speed) >= self.redetect_min_speed_mps
        self._p = self.persistency.update(self._p, redetected)
        _after_update_kernel(stamp_s, float(self.persistency.min_age_s), float(self.deleter.p_delete), has_m,
                             updated, radius_best, speed, self._p, self._t_start,
                             self._n_steps, self._t_last_step, self._p_max, self._low_since,
                             self._t_last_update, self._n_scans, self._extent, self._max_speed)
        small = (self._extent <= self._small_extent_m) & (speed <= self.peel_max_speed_mps)
        return self._p_max >= self.persistency.threshold, np.minimum(self._extent, 3.0), small

    def _associate(self, centroids_m: np.ndarray) -> np.ndarray:
        """(T, M) beta of every track (lost tracks: 0) after the associator's update of the
        tracks that are not lost."""
        if not np.count_nonzero(self._lost):
            if type(self.associator).associate in _OVERWRITING_ASSOCIATE:  # the predicted array is the step's own
                res = self.associator.associate(self._particles, self._weights, centroids_m, self._rng,
                                                overwrite_particles=True)
            else:
                res = self.associator.associate(self._particles, self._weights, centroids_m, self._rng)
            self._particles, self._weights = res.particles, res.weights
            return res.beta
        act = ~self._lost
        beta = np.zeros((self.n_tracks, centroids_m.shape[0]))
        if act.any():
            res = self.associator.associate(self._particles[act], self._weights[act], centroids_m, self._rng)
            self._particles[act], self._weights[act] = res.particles, res.weights
            beta[act] = res.beta
        return beta

    def _revive(self, stamp_s: float, new: np.ndarray, centroids_m: np.ndarray,
                pos_m: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """Give lost tracks the new-track segments that lie within their revival gate
        (``revive_gate_m + revive_gate_mps`` x time since the last update, from the lost track's
        predicted mean ``pos_m``), nearest pairs first, one segment per track: (the segments
        that still start tracks, [(track row, segment)] revived).

        Why: a walker lost behind an occluder (a tree, a parked car) comes back as a new track
        whose HMM starts again from the prior; flagged in half the scans it does not confirm
        before it is deleted, and its identity is lost either way. A revived track keeps its id,
        its verdict (its P(Persistent) maximum) and its velocity particles; its positions move
        to the segment, its P(Persistent) restarts no lower than a new track's."""
        lost = np.flatnonzero(self._lost)
        d = np.hypot(*(centroids_m[new][:, None, :] - pos_m[lost][None]).transpose(2, 0, 1))  # (K, L)
        gate = self.revive_gate_m + self.revive_gate_mps * (stamp_s - self._t_last_update[lost])
        d = np.where(d <= gate[None], d, np.inf)
        pairs: list[tuple[int, int]] = []
        while np.isfinite(d).any():  # a handful of lost tracks and new segments per scan
            k, li = np.unravel_index(np.argmin(d), d.shape)
            pairs.append((int(lost[li]), int(new[k])))
            d[k, :] = np.inf
            d[:, li] = np.inf
        if not pairs:
            return new, pairs
        rows = np.array([i for i, _ in pairs])
        segs = np.array([j for _, j in pairs])
        parts = self._particles[rows]
        jitter = self.initiator.position_sigma_m * self._rng.standard_normal(parts[..., :2].shape)
        parts[..., :2] = centroids_m[segs][:, None, :] + jitter
        self._particles[rows] = parts
        self._weights[rows] = 1.0 / self._weights.shape[1]
        self._lost[rows] = False
        self._t_last_update[rows] = stamp_s
        self._n_scans[rows] += 1
        self._p[rows] = np.maximum(self._p[rows], self.persistency.initial(np.ones(rows.size, dtype=bool)))
        self._low_since[rows] = np.nan
        self._small_since[rows] = np.nan
        self._hist_t[rows] = np.nan
        self._hist_t[rows, 0] = stamp_s
        self._hist_xy[rows, 0] = centroids_m[segs]
        return np.setdiff1d(new, segs), pairs

    def _small(self, vel_mps: np.ndarray) -> np.ndarray:
        """(T,) bool: pedestrian-sized tracks for :func:`peel_claimed`: extent at most
        ``peel_max_extent_m`` and estimated speed at most ``peel_max_speed_mps`` (a bike seen
        from the side is as long as two walkers abreast, but faster)."""
        speed = np.hypot(vel_mps[:, 0], vel_mps[:, 1])
        return (self._extent <= self._small_extent_m) & (speed <= self.peel_max_speed_mps)

    @property
    def _small_extent_m(self) -> float:
        """Pedestrian-sized extent: ``pair_max_extent_m`` with :func:`split_pairs` on (a car's
        corner is 0.5-0.7 m in radius, a pair's measurement ~0.45), else ``peel_max_extent_m``."""
        return self.pair_max_extent_m if self._pairs_on else self.peel_max_extent_m

    @property
    def _pairs_on(self) -> bool:
        """Whether :func:`split_pairs` runs: ``pair_span_m`` set and the peeling rule (``peel_m``) off."""
        return self.pair_span_m > 0 and self.peel_m <= 0

    def _displacement(self, stamp_s: float, z_m: np.ndarray) -> np.ndarray:
        """(T,) distance from (T, 2) measured centroids ``z_m`` to each track's newest recorded
        centroid at least ``redetect_window_s`` old (NaN for a track younger than that), and
        (T, 2) those recorded centroids (odom)."""
        t = self._hist_t
        old = t <= stamp_s - self.redetect_window_s  # NaN slots compare False
        k = np.argmax(np.where(old, t, -np.inf), axis=1)
        ref = self._hist_xy[np.arange(t.shape[0]), k]
        d = np.hypot(*(z_m - ref).T)
        return np.where(old.any(axis=1), d, np.nan), ref

    def _record(self, stamp_s: float, z_m: np.ndarray, updated: np.ndarray) -> None:
        """Write the updated tracks' centroids into their oldest slot when their newest is at
        least ``redetect_window_s / (slots - 2)`` old (slots then span more than a window)."""
        t = self._hist_t
        newest = np.nanmax(np.where(np.isnan(t), -np.inf, t), axis=1)
        write = updated & (stamp_s - newest >= self.redetect_window_s / (_HISTORY_SLOTS - 2))
        if not write.any():
            return
        rows = np.flatnonzero(write)
        k = np.argmin(np.where(np.isnan(t[rows]), -np.inf, t[rows]), axis=1)
        self._hist_t[rows, k] = stamp_s
        self._hist_xy[rows, k] = z_m[rows]

    def _settle_heirs(self, stamp_s: float, updated: np.ndarray, redetected: np.ndarray, est: np.ndarray,
                      pos_m: np.ndarray) -> None:
        """The tracks started on a cut run whose parent was established (``pair_inherit_persistency``):
        count their Redetected observations within the persistency's ``min_age_s`` of their start (the
        first, at the start, counts); at its first update from that age on (tracked as long as any
        track's verdict needs), one with ``pair_inherit_min_redetected`` of them that still walks beside
        its parent (means ``pos_m`` within ``pair_parent_m``) takes the parent's P maximum (``_p_max``
        and ``est`` in place); any other (a run on a pole or a bag the walker passed, left behind; a
        parent gone) earns its verdict alone."""
        ids = self._ids
        centre = self._centre_heirs_on
        age_s = self.centre_heir_min_age_s if centre and self.centre_heir_min_age_s > 0 else self.persistency.min_age_s
        for tid in list(self._pair_heirs):
            rec = self._pair_heirs[tid]
            k = int(np.searchsorted(ids, tid))
            if k >= ids.size or ids[k] != tid:
                del self._pair_heirs[tid]
                continue
            if stamp_s - rec.born_s < age_s:
                rec.redetected += bool(redetected[k])
                continue
            if not updated[k] and rec.redetected >= self.pair_inherit_min_redetected:
                continue  # decided at its next update
            del self._pair_heirs[tid]
            q = int(np.searchsorted(ids, rec.parent_id))
            if (rec.redetected >= self.pair_inherit_min_redetected and q < ids.size and ids[q] == rec.parent_id
                    and not self._lost[q] and np.hypot(*(pos_m[k] - pos_m[q])) <= self.pair_parent_m
                    and not (centre and self.centre_heir_walkers
                             and max(self._max_speed[k], self._max_speed[q]) > self.peel_max_speed_mps)):
                self._p_max[k] = max(self._p_max[k], rec.parent_p_max)
                est[k] = self._p_max[k] >= self.persistency.threshold

    def _pair_parents(self, new: np.ndarray, peeled: np.ndarray, centroids: np.ndarray, pos: np.ndarray,
                      small: np.ndarray) -> np.ndarray | None:
        """(K,) per new segment of ``new``, the row of the track a cut run's new track takes after
        (``pair_inherit_*``): the nearest live pedestrian-sized track (``small``, means ``pos``) within
        ``pair_parent_m`` of the run's centroid, -1 for none or a segment that is no cut run; None
        when no segment has one."""
        parents = np.full(new.size, -1, dtype=np.int64)
        cand = small & ~self._lost
        if not cand.any():
            return None
        rows = np.flatnonzero(cand)
        for k in np.flatnonzero(peeled[new]):
            d = np.hypot(*(pos[rows] - centroids[new[k]]).T)
            i = int(np.argmin(d))
            if d[i] <= self.pair_parent_m:
                parents[k] = rows[i]
        return parents if (parents >= 0).any() else None

    @property
    def _centre_heirs_on(self) -> bool:
        """Whether tracks started by the initiator's centre rule beside a walker are heirs
        (``centre_inherit`` with ``centre_exclusion_m`` set, and :func:`split_pairs` off or
        ``centre_inherit_with_pairs``: then a cut run's track keeps its cut-run parent)."""
        return (self.centre_inherit and getattr(self.initiator, "centre_exclusion_m", 0.0) > 0
                and (not self._pairs_on or self.centre_inherit_with_pairs))

    def _centre_parents(self, new: np.ndarray, centroids: np.ndarray, pos: np.ndarray,
                        updated: np.ndarray) -> np.ndarray | None:
        """(K,) per new segment of ``new``, the row of the track it takes after (``centre_inherit``):
        the nearest live track updated this scan and small by the initiator's centre rule (extent at
        most ``centre_max_extent_m``: the walker whose companion the segment is, which the return rule
        would have let no track start beside) within ``pair_parent_m`` of its centroid, -1 for none;
        None when no segment has one. The heir then earns the parent's P maximum by
        :meth:`_settle_heirs`' rule, as a cut run's track does."""
        small = updated & (self._extent <= self.initiator.centre_max_extent_m) & ~self._lost
        if not small.any():
            return None
        return self._pair_parents(new, np.ones(centroids.shape[0], dtype=bool), centroids, pos, small)

    def _initiate(self, stamp_s: float, new: np.ndarray, centroids: np.ndarray, batch: SegmentBatch,
                  odom_T_base: Pose2D, parents: np.ndarray | None = None) -> list[TrackObservation]:
        n = new.size
        parts = self.initiator.particles(centroids[new], self._rng)
        if self._trig:
            parts = with_trig(parts)
        p = parts.shape[1]
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._next_id += n
        p0 = self.persistency.initial(_filled(n, True, bool))
        self._append_particles(parts)
        self._weights = np.concatenate([self._weights, _filled((n, p), 1.0 / p)])
        self._ids = np.concatenate([self._ids, ids])
        stamps = _filled(n, stamp_s)
        self._t_start = np.concatenate([self._t_start, stamps])
        self._t_last_update = np.concatenate([self._t_last_update, stamps])
        self._t_last_step = np.concatenate([self._t_last_step, stamps])
        ones = _filled(n, 1, np.int64)
        self._n_scans = np.concatenate([self._n_scans, ones])
        self._n_steps = np.concatenate([self._n_steps, ones])
        self._p = np.concatenate([self._p, p0])
        zeros = np.zeros(n)
        nans = _filled(n, np.nan)
        if parents is not None:  # a cut run's track whose parent is established: its P maximum once it moves
            for k, i in enumerate(parents.tolist()):
                if i >= 0 and self._p_max[i] >= self.persistency.threshold:
                    self._pair_heirs[int(ids[k])] = _Heir(float(self._p_max[i]), 1, stamp_s, int(self._ids[i]))
        self._p_max = np.concatenate([self._p_max, zeros])
        self._p_seen = np.concatenate([self._p_seen, p0])
        self._low_since = np.concatenate([self._low_since, nans])
        self._lost = np.concatenate([self._lost, np.zeros(n, dtype=bool)])
        self._max_speed = np.concatenate([self._max_speed, zeros])
        self._extent = np.concatenate([self._extent, zeros])
        self._small_since = np.concatenate([self._small_since, nans])
        self._run_extent = np.concatenate([self._run_extent, zeros])
        hist_t = _filled((n, _HISTORY_SLOTS), np.nan)
        hist_t[:, 0] = stamp_s
        hist_xy = np.zeros((n, _HISTORY_SLOTS, 2))
        hist_xy[:, 0] = centroids[new]
        self._hist_t = np.concatenate([self._hist_t, hist_t])
        self._hist_xy = np.concatenate([self._hist_xy, hist_xy])
        self._first_xy = np.concatenate([self._first_xy, centroids[new]])
        self._travel = np.concatenate([self._travel, zeros])
        return batch.observations(list(range(n)), new.tolist(), stamp_s, ids.tolist(), odom_T_base, [0.0] * n,
                                  [True] * n, p0.tolist())

    def _append_particles(self, parts: np.ndarray) -> None:
        """``_particles`` with the rows ``parts`` (K, P, D) after them: written into the buffer's
        spare rows (a new buffer of twice the rows when there are too few, or when ``_particles``
        is not the buffer's view)."""
        cur, n, k = self._particles, self._particles.shape[0], parts.shape[0]
        buf = None if self._particles_view is None else self._particles_view.base
        if (cur is not self._particles_view or buf is None or buf.shape[0] < n + k or buf.shape[1:] != cur.shape[1:]
                or buf.dtype != cur.dtype):
            buf = np.empty((max(2 * (n + k), 16), *cur.shape[1:]), dtype=cur.dtype)
            buf[:n] = cur
        buf[n:n + k] = parts
        self._particles = self._particles_view = buf[:n + k]
