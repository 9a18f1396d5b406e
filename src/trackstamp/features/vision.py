"""The 940 generic vision features of a camera ROI (paper §5.1) and its box size, as a scikit-learn transformer.

Input: ``RoiCrops``, the crops with their boxes in the camera image (the box's size is lost when
the crop is resized). The paper lists the families but not their sizes; ours, for an ROI resized
to 64 × 64 RGB (``roi_size_px``) and grey = ITU-R 601 luma in [0, 1]:

=====================  =====  ==============================================================
block                  size   definition
=====================  =====  ==============================================================
``pyramid_stats``        84   steerable pyramid (Simoncelli & Freeman 1995; pyrtools
                              ``SteerablePyramidFreq``, height 3, order 3 = 4 orientations)
                              of grey: 14 bands (high-pass residual, 3 × 4 oriented,
                              low-pass residual) × (mean, std, skewness, kurtosis, min, max)
``pyramid_lowpass``     192   the low-pass residual coefficients (8 × 8 at 64 px) of the same
                              steerable pyramid built on each of R, G and B in [0, 1], as
                              pyrtools returns them (row-major, R then G then B)
``hist_rgb``             27   3D histogram of RGB, 3 × 3 × 3 bins, normalised to sum 1
``hist_hsv``             64   3D histogram of HSV (OpenCV ranges), 4 × 4 × 4, sum 1
``haar``                195   Haar-like features (Viola & Jones 2004) from the integral image:
                              5 kinds (two-rectangle left−right and top−bottom,
                              three-rectangle horizontal and vertical centre−sides, four-
                              rectangle diagonal) in every window of 1 × 1, 2 × 2, 3 × 3
                              and 5 × 5 grids over the ROI (39 windows); each is the
                              mean-intensity difference divided by the ROI's grey std
``canny_grid``           36   Canny edges (thresholds 50/150 on 8-bit grey): fraction of edge
                              pixels in each cell of a 6 × 6 grid (cell of pixel row/column
                              i: ⌊6 i / side⌋)
``canny_count``           1   number of edge pixels / number of pixels
``hough_lines``           6   probabilistic Hough lines on the edges (``cv2.HoughLinesP``,
                              ≥ 30 % of the ROI side long): count, count per orientation
                              bin (0°, 45°, 90°, 135° ± 22.5°), mean length / ROI side
``sift_bow``            160   dense SIFT (``cv2.SIFT`` on the ROI at half size: 5 × 5 grid of
                              keypoints, support a quarter of the side) coded
                              against a 160-word vocabulary learned on the training ROIs
                              (``MiniBatchKMeans``): normalised word histogram
``phog``                168   pyramid HOG (Bosch et al. 2007; ``skimage.feature.hog``,
                              8 unsigned orientations, one L2-Hys-normalised cell per block)
                              at 1 × 1, 2 × 2 and 4 × 4 cells: 8 × (1 + 4 + 16)
``mser``                  7   MSER regions (``cv2.MSER``): count, area mean / std / min / max
                              (as fractions of the ROI), mean bounding-box aspect
                              (min side / max side), fraction of the ROI covered
``box_size``              3   log width, log height, log width / height of the ROI's box in
                              camera pixels (``RoiCrops.boxes_px``; not the paper's)
=====================  =====  ==============================================================

Total 84 + 192 + 27 + 64 + 195 + 36 + 1 + 6 + 160 + 168 + 7 = **940** from the crop, + 3 = **943**.
Layout 3 (``LAYOUT_VERSION``); a model folder saved with layout 2 (940 columns) is refused.

Why the low-pass coefficients (session 4; they replaced a block of oriented-band energies per
quadrant, the 4 × 4 Haar grid, a 4-bin RGB histogram and an 8 × 8 Canny grid, which the
LogitBoost rarely picked): they are the pyramid's own coarse picture of the ROI in colour, the
object's silhouette and colours at 1/8 of the side. Every other block is built on pixels or
gradients, which the camera corruption of Fig. 8 (N(0, 1) on every channel of [0, 1] pixels)
destroys; the low-pass residual averages the noise away. Measured with the 5-fold CV by track
of ``experiments.cv`` (vision LogitBoost), old → new blocks, seeds 3001+3002 / 3101+3102:
Table 2 trained on true labels 93.6 → 93.9 / 94.1 → 94.2 %, on unsupervised labels 91.9 → 93.2
/ 91.1 → 89.4 % (σ 2.8 → 4.2 over the folds there); Fig. 8 self-supervised with every ROI
corrupted 87.0 → 87.2 / 81.6 → 82.5 %; trained and tested on 100 %-corrupted ROIs with true
labels 87.1 → 89.3 / 84.6 → 84.5 %. A small gain on the first set that the second does not confirm.

Noise-adaptive smoothing (option ``denoise``, config ``samples.vision_denoise``; **off** by
default because it did not help on held-out data): before every block, an ROI whose colour
noise (``noise_level``: robust MAD of a 3 × 3 residual on the opponent colour channels at half
resolution, which cancels luminance texture) exceeds ``noise_threshold`` is blurred with a
Gaussian sized from its grey noise level (``smoothing_sigma_px``); clean ROIs measure far below
the threshold (simulated: colour level ≤ 0.006; 200 KITTI ROIs ≤ 0.010; Fig. 8's corrupted ROIs
≥ 0.0125) and are left unchanged, so the option changes nothing on clean data. Measured with
the 5-fold CV of ``experiments.cv`` on seeds 3001+3002 (6 shares 0–100 %), off → on: Fig. 8
self-supervised LogitBoost 92.7/90.4/89.2/88.5/87.9/88.6 → 92.7/89.8/88.0/87.5/86.2/87.1 %, the
retraining on true labels at 100 % 89.0 → 86.5 %, supervised at 100 % 22.0 → 29.7 %; Table 2
unchanged (vision LogitBoost UL 93.3, SVM UL 94.9). Seeds 3101+3102 (shares 0 and 100 %):
self-supervised LogitBoost at 100 % 85.2 → 82.9 %, SVM 86.2 → 85.3 %, true-label retraining
85.8 → 83.8 %; Table 2 unchanged. Smoothing takes away more than it gives:
the corrupted features without it still carry ~89 % (which of their parts the blur removes is not measured).

Which blocks carry the class under Fig. 8's noise (session 8; LogitBoost, true labels, 5-fold by track, 1,299 labelled
ROIs of held-out campus seeds 3101 + 3102, 300 s each; block alone, clean / every ROI
corrupted): pyramid_stats 88.1 / 80.3 %, pyramid_lowpass 94.2 / 84.5, haar 91.6 / 74.8,
mser 63.1 / 71.8, hist_rgb 87.1 / 72.8, sift_bow 88.8 / 70.5, hist_hsv 94.2 / 68.0, phog
92.1 / 66.7, canny_count 65.3 / 63.3, hough_lines 73.2 / 61.7, canny_grid 91.1 / 60.1 (63 % is
the majority class); all 940: 97.9 / 87.3 %; of the 120 stumps trained on the corrupted ROIs
82 are pyramid_stats or low-pass, 21 Haar (session 10: most of those pyramid_stats "stumps" are
LogitBoost's constant steps, which it records as feature 0, ``pyramid_stats`` high-pass mean, a
float round-off value of ~1e-10: 41 of 120 per fold on clean 3201 + 3202 ROIs, 31 on corrupted
ones, true labels, 5 folds by track; see the session-10 paragraph below). Most ROIs are smaller than the 64 px crop (median
46 × 30 px), so their noise is enlarged, not averaged, and only the coarse picture survives,
and (our reading, not measured) the grain of the enlarged noise, which tells the ROI's native
size and aspect to the pyramid's band statistics. The clipped noise also shrinks every channel towards 0.5 by about one affine map
(E[clip(x + N(0, 1))] runs from 0.32 to 0.68 over x in [0, 1]), so a clean-trained stump
threshold means something else on a noisy ROI, which an additive stump model cannot undo when
clean and noisy ROIs are mixed. A variant cancelling that map was measured and not kept: the low-pass block standardised
per ROI (less the mean of its 192 coefficients, over their std) and the Haar differences
divided by the std of the low-pass grey picture instead of the (noise-dominated) grey std.
Measured on 3101 + 3102 (2,456 ROIs): with true labels
(10 folds, paired) clean −0.2 ± 0.2, all corrupted +0.6 ± 0.5, 80 % corrupted +2.3 ± 0.7
points; but the Fig. 8 curves of ``experiments.cv`` (5 folds, shares 0 / 60 / 80 / 100 %),
off → on: self-supervised 97.2 / 88.9 / 86.0 / 86.9 → 96.4 / 88.1 / 86.8 / 87.3 % (paired
−0.8 ± 0.4, −0.8 ± 0.8, +0.8 ± 0.5, +0.5 ± 0.1), vision LogitBoost UL (Table 2) 97.6 → 96.6 %,
the true-label retraining 97.4 / 89.0 / 86.6 / 88.3 → 97.7 / 90.4 / 87.9 / 86.6 %; the
low-pass standardisation alone 96.6 / 87.5 / 86.2 / 87.2 %, UL 96.7 %. Also tried there and
no better: the existing ``denoise`` smoothing applied to every block but the pyramid's
(all corrupted 87.2 %, 80 % 87.2 %, true labels) or together with the variant (88.6, 88.4 %);
a fixed Gaussian blur of 1.5 px before those blocks (clean 96.0, all corrupted 88.0 %); colour
histograms of the crop averaged in 4 × 4 blocks with the variant (clean −0.4, 80 % +1.7).

De-biasing of the low-pass block (session 10; measured, not landed: the patch is kept outside the
repo): an ROI the colour-noise detector of ``denoise`` flags (``noise_level`` above
``noise_threshold``; on campus 3201 + 3202 the 6,163 clean ROIs measure ≤ 0.0073, their corrupted
copies ≥ 0.0129) has its 192 low-pass coefficients mapped back through the inverse of
E[clip(x + N(0, σ²), 0, 1)] (σ = 1), so that a noisy ROI's coarse
picture estimates the clean one instead of a copy shrunk towards 0.5. Clean ROIs are not flagged
and keep their features bit for bit, so Table 2/3 do not move. A stump model is unchanged by any
increasing map of one feature, so the option can only act where clean and corrupted ROIs are
mixed (Fig. 8 at 0 % and 100 % are identical with and without it); it aligns the two kinds for
one stump threshold. Measured with ``experiments.cv``'s folds and ``_fig8`` (vision LogitBoost,
shares 0/20/40/60/80/100 %), off → on, campus 3201 + 3202 (tuning): self-supervised
95.3/93.2/91.4/89.7/89.3/89.1 → 95.3/93.9/91.6/90.7/89.5/89.1 % (paired over the 5 folds
+0.7 ± 0.2, +0.1 ± 0.3, +0.9 ± 0.4, +0.2 ± 0.5 at 20–80 %), retrained on true labels
96.8/94.1/92.5/90.7/89.8/90.0 → 96.8/94.5/93.0/91.5/90.6/90.0 %; campus 3101 + 3102 (check):
self-supervised 94.3/91.4/88.9/87.6/87.8/87.0 → 94.3/91.8/89.0/88.2/88.2/87.0 % (paired +0.4 ± 0.2,
+0.1 ± 0.4, +0.5 ± 0.5, +0.4 ± 0.4), true-label retraining 96.4/91.5/89.6/89.1/87.9/87.5 →
96.4/92.3/90.5/88.9/88.5/87.5 %; the supervised curve (trained on clean ROIs) falls further,
84.2/70.7/57.4/44.6/30.9 → 83.7/69.9/55.8/42.2/27.7 % at 20–100 % (3201 + 3202: −0.3 to −1.8), as
the inverse map enlarges the noise by ~2.7 along with the signal. Not landed because the gain is small and the map is the inverse for Fig. 8's own noise (σ = 1):
a real camera whose colour noise crosses the threshold would get its coarse picture's contrast
stretched by ~2.7 for noise that does not shrink it. Cost 0.3 ms CPU per ROI for the detector.
Also measured on 3201 + 3202 and not kept (shares as above, self-supervised): a 153-column coarse
layout block (luma and opponent-colour means on 2 × 2 and 4 × 4 cells, row and column luma
profiles of 8 bands, each raw and standardised by the spread of the 4 × 4 luma means) appended to
the 940, 95.3/92.8/91.1/91.5/89.8/88.9 % (LogitBoost on all labelled ROIs, true labels, took 10
of its 120 stumps from it on clean ROIs, 26 on corrupted ones); the same with the noisy ROIs' raw means de-biased, together with the
low-pass de-biasing and the vocabulary cut to 64 words (997 columns),
95.0/92.8/92.1/91.3/90.3/88.9 %, true-label retraining 97.1/94.5/93.4/91.6/91.1/90.8 %.
Six directional-grain columns appended to the 940 (lag-1/2/4 autocorrelation of the grey residual
less its 9 × 9 box mean, along x and along y): on corrupted ROIs lag 1 correlates 0.93 / 0.96 with
1 / native width / height, so the enlarged noise's grain does tell the ROI's native size (the reading
above), but self-supervised 95.2/92.9/91.1/90.7/89.7/89.1 %: the pyramid's band statistics carry it already.
The 100 % point is bounded by what the corrupted crops carry (true-label retraining ~90 % here,
~87.5 % on 3101 + 3102), not by the labels; no block measured here raised it by more than the
folds' spread. LogitBoost (``learning.logitboost``, not this module) takes ~1/3 of its steps as
constant steps on these features: float32 weight sums round a valid split's side to 0, its gain
becomes inf or NaN and ``argmax`` picks it. Skipping non-finite gains (measured, not landed:
another module) left no constant step and moved, on 3201 + 3202, vision LogitBoost TL 97.1 → 98.0 %,
UL 95.9 → 95.3 %, Fig. 8 self-supervised 95.3/93.2/91.4/89.7/89.3/89.1 →
94.8/92.7/91.4/89.6/89.1/88.7 %, true-label retraining 96.8/94.1/92.5/90.7/89.8/90.0 →
97.8/94.2/92.3/90.7/89.9/89.9 %: the constant steps act as shrinkage under the noisy unsupervised labels.
With that fix the de-biasing still moved self-supervised by +0.6/+0.8/+0.8/+0.3 points at 20–80 %.
Session 11 (FIG8B): the vision LogitBoost's iterations 40 → 80 (``classifier.logitboost_iterations_vision``;
ν = 0.5 had left 40 short) raised the true-label retraining at 100 % by +0.4 to +0.7 and self-supervised by
+0.2 to +0.9 at every share on 3401 + 3402 and 3101 + 3102 (figures in config.py); 3101 + 3102 is still below
90 % at 60–100 % (89.5/88.4/88.4) and so is its true-label bound at 80–100 % (89.4/89.5): the features, not
the labels or the boosting, still bound those points.
Session 11 (FIG8C; measured, not landed, patch kept outside the repo): LogitBoost weak learners of depth 2
(two-level regression trees, each side of the root split split again by the same weighted least-squares
search; vision only, ν 0.5, 80 iterations), so that "this crop is corrupted" and "trust fine detail only
when it is not" can meet in one weak learner. Fig. 8 self-supervised at 60/80/100 % (``experiments.cv``
folds and ``_fig8``, 5 folds by track), stumps → depth 2: campus 3201 + 3202 90.9/90.6/89.8 →
92.1/90.7/90.4 (paired +1.2/+0.1/+0.6); 3401 + 3402 90.6/90.0/89.7 → 90.9/89.3/88.8 (paired
+0.4/−0.7/−0.9, lower in 5 of 5 folds at 80 and at 100 %), while its true-label retraining rose
(91.4/90.6/90.4 → 91.8/90.7/90.8): the deeper trees fit the unsupervised labels' errors as readily as the
interaction; 40 depth-2 iterations on 3401 + 3402: 90.4/89.1/88.3. Not checked on 3101 + 3102 (it
failed a tuning pair); fitting ~1.7x the stumps' time at 80 iterations.
A per-crop noise-level feature (e.g. ``noise_level``) was not added: the 940 already tell a corrupted crop
from a clean one by one threshold, ``pyramid_stats`` column 15 (finest-level oriented band 2, kurtosis)
at 99.99 % and ``canny_count`` at 99.98 % of the 5,906 ROIs of 3401 + 3402 with both copies, so a stump can already split
on "corrupted"; what a noise feature would add is only the interaction above.
Session 12 (FIG8D; measured, none landed): columns appended to the 940, each computed the same way on every crop
(clean or corrupted), Fig. 8 self-supervised at 0/60/80/100 % (``experiments.cv`` folds and ``_fig8``'s fits,
5 folds by track, vision LogitBoost ν 0.5, 80 iterations), tuning pair 3401 + 3402 (base 95.9/90.6/90.0/89.7),
paired differences over the folds: PCA of the low-pass block (32 components fitted on the clean ROIs)
−0.1/+0.4/−0.5/−0.3 (3201 + 3202: +0.2/+0.3/−0.8/+1.1); the low-pass picture's 2-D DCT in luma/opponent
channels, 4 × 4 lowest frequencies (48) +0.2/+0.2/−0.2/+0.3; PHOG of the grey crop blurred with σ = 2 px (168)
+0.1/−0.1/−0.7/−0.2; whole-ROI luma/opponent mean, std, 10/90 % quantiles, centre-minus-border contrast and 8-band
row/column luma profiles (31) +0.1/+0.3/−0.4/−0.5; RGB/HSV histograms of the crop averaged in 4 × 4 blocks (91)
+0.6/−0.0/−0.5/−0.6; Haar differences not divided by the grey std (195) +0.2/−0.1/−0.6/+0.1; a native-resolution
profile (grey crop resized to n = 12…56 px along x, resp. y, and back: mean error over the error at 12 px, 16
columns; correlates 0.82 / 0.63 with log native width / height on clean crops, 0.95 / 0.90 on corrupted ones)
−0.1/+0.5/−0.4/−0.4 (3201 + 3202: −0.3/+0.8/−0.1/+0.3). The only consistent gain: the ROI box's log width, log
height and log aspect in camera pixels (3 columns from the samples, untouched by the noise) +0.0/+0.8/+0.5/+0.5,
3201 + 3202 +0.5/+1.1/+0.2/+1.4; checked on 3101 + 3102 (base 95.9/89.5/88.4/88.4): 95.9/90.0/89.0/89.2
(+0.0/+0.5/+0.6/+0.8), true-label retraining 96.7/90.1/89.4/89.5 → 97.2/91.4/89.4/90.3, still below 90 % at
80–100 %; not landed then because the transformer saw only the resized 64 px crops (landed in session 14 as
the ``box_size`` block, see below). Classifier side on 3401 + 3402, same shares: ``max_z``
2 +0.3/−0.0/−0.4/+0.2; ``max_bins`` 32 +0.1/+0.3/−0.5/−0.2; stochastic boosting (each iteration's stumps on a
fresh random half of the samples) −0.1/−0.2/−1.0/−0.7; dropping the sift_bow, hist_hsv, canny_grid, phog and
hough_lines blocks 93.7/–/89.0/89.3 at 0/80/100 %; depth-2 trees at ν 0.25 with 160 iterations (FIG8C's patch),
fold 0 only (stopped: 200 s per fold), 97.3/89.3/88.4/87.5 against the stumps' 96.2/89.0/89.5/88.7. Most variants
land 0.4–0.7 below the base at 80 % on 3401 + 3402: adding any block moves those points by about that much, so
differences under ~0.5 are within what a changed stump sequence does by itself.

Session 14 (FIG8E): the ``box_size`` block landed (layout 3): ``RoiCrops`` carries each ROI's box in
the camera image from every caller (``experiments.dataset``, ``pipeline.run``, ``pipeline.online``,
``pipeline.design``, ``bench.vision``), and a model folder saved with layout 2 is refused at load.
Checked once on 3101 + 3102 (the lead's session-13 set, ``experiments.cv`` folds, vision LogitBoost
ν 0.5, 80 iterations; shares 0/20/40/60/80/100 %): self-supervised 96.5/93.5/92.4/90.6/90.5/88.8 →
96.2/93.8/93.5/91.7/90.4/89.5 % (paired over the 5 folds −0.3 ± 0.2, +0.3 ± 0.4, +1.0 ± 0.4,
+1.0 ± 0.4, −0.1 ± 0.5, +0.7 ± 0.3), true-label retraining 97.2/94.3/93.0/91.4/90.8/89.2 →
97.3/94.8/93.9/92.3/91.3/91.0 % (+0.1 … +1.8, higher in 4 or 5 of 5 folds from 20 % on): with the box
the corrupted ROIs now carry more than 90 % at every share, but self-supervised stays below 90 % at
100 % (there the unsupervised labels now cost 1.5 points). Also measured, on the tuning pairs, against
the box_size features (shares 0/60/80/100 %, paired over the folds; not landed): the box's position
(centre column, top and bottom rows over the image size) and its number of clipped sides, 3401 + 3402
+0.0/+0.5/+0.0/+0.5, 3201 + 3202 +0.0/−0.1/+0.4/+0.2 (within what a changed stump sequence moves;
and the position tells the camera's mounting and the scene, not the object); the clipped-side flags
alone (5 % of the boxes touch a side) +0.0/−0.2/−0.1/+0.1 and ±0.0 (no stump took them); the crop
features computed at 32 px instead of 64 (the median ROI is ~46 × 30 px, so at 32 px its noise is
no longer enlarged, only averaged; 796 columns) in place of the 64 px ones −0.3/+0.0/−0.2/+0.5 and
−0.3/−0.3/+0.7/−0.3, beside them (1,739 columns, ~1.4× the extraction time) +0.1/+0.3/−0.1/+0.3 and
+0.4/+0.5/+0.6/−0.3: no consistent gain at 80–100 %.

Session 18 (FIG8; measured, none landed; the features and the corruption unchanged). Where the
errors at 100 % corrupted are, tuning pairs campus 3201/3202 | 3401/3402 (cache v10, ``experiments.cv``'s
folds, labels and ``_fit``, general samples with an ROI; self-supervised / true-label retraining at 0 and
100 %: 97.4 / 98.1, 92.1 / 92.3 | 97.7 / 98.0, 92.0 / 91.5): half the errors are bikes (bike recall 55 | 64 %
against 81 | 88 % clean; bike → pedestrian 100 | 93, bike → car 33 | 32 of 236 | 257 errors; then
car → pedestrian 44 | 62, pedestrian → bike 35 | 46), the most with a box 32–48 px high (27 | 25 % of
the samples, 45 | 33 % of the errors). Boxes ≤ 32 px high are 9 % of the samples and 11 | 8 % of the errors
(accuracy 90.3 | 92.7 %): not over-represented; their corrupted training ROIs weighted 0.3 moved 100 % by
−0.18 ± 0.35 on 3201/3202 (the only pair run). The
labels cost nothing on these pairs (the folds' unsupervised labels of the training ROIs are 99.1 | 98.6 % right;
self-supervised minus true-label retraining at 100 % −0.3 | +0.5): the classifier on the corrupted crops
is the bound. Classifier variants, paired over the 5 folds, self-supervised at 0 / 100 %: class-balanced
sample weights (LogitBoost's Newton weights × n / (J n_class)) −0.1 / +0.15 | −0.0 / −0.3; iterations (one
240-iteration fit read at 20…240) 40 / 80 / 160 / 240: 97.1/97.4/97.8/97.7 and 91.6/92.1/92.4/92.3 |
97.6/97.7/97.9/97.7 and 91.5/92.0/91.2/91.2 (more iterations help one pair and cost the other 0.7 at
100 %); ν 0.25 at 80 / 160 / 240 / 320 iterations (3401/3402 only) 97.8/97.5/97.8/97.9 and
91.7/91.9/91.3/91.2; a random half of the columns searched per iteration +0.2 / −0.1 (3201/3202 only); the
vision LD alone 95.8 / 87.9 (3201/3202); a shrinkage LDA's (Ledoit-Wolf, z-scores) three class scores,
out-of-fold over 5 track folds on the training rows, appended as columns for the LogitBoost
+0.50 ± 0.15 / +0.37 ± 0.27 (5 and 4 of 5 folds up) | +0.29 ± 0.57 / −0.24 ± 0.24 (1 of 5 up at 100 %), and
with the LDA on the pyramid_stats, low-pass and box columns only −0.24 / −0.45 on 3401/3402 (not run on
3201/3202). None holds on both pairs; 3101/3102 was not checked.

Session 19 (FIG9; measured, none landed; the features and the corruption unchanged). The crops of campus
3201/3202 kept by streaming its logs again at the session's code (HEAD 74ae27a; their 5,376 ROIs give the
set's features back to float32 round-off), candidate blocks computed offline and Fig. 8 run with
``experiments.cv``'s folds, labels and ``_fit`` (vision LogitBoost ν 0.5, 80 iterations); self-supervised
at 80 / 100 % corrupted, base 92.37 / 91.99 (true-label retraining 92.55 / 92.99, as the lead's fast CV),
paired differences over the 5 folds (self-supervised; true-label retraining): the low-pass block replaced
by a 16 × 16 colour grid, the 64 px crop area-averaged in 4 × 4 blocks (768 columns), −0.22 / −0.45;
−0.13 / −0.89; that grid appended to the 943 −0.02 / +0.17; −0.01 / −0.38; the low-pass block replaced by
a 12 × 12 grid area-averaged from the ROI at its native resolution (noise added there, not enlarged; 432)
−0.23 / −0.33; −0.30 / −0.99; ``hist_rgb`` and ``hist_hsv`` of the 16 × 16 grid instead of the crop's
pixels −0.07 / +0.11; +0.05 / −0.42; Haar on the 16 × 16 grid's grey in place of the crop's −0.09 / +0.11;
+0.21 / −0.49; PHOG on the ROI area-averaged to 32 px, from the native ROI +0.18 / +0.24; +0.15 / +0.09,
from the 64 px crop −0.17 / +0.06; −0.03 / +0.09; those histograms, Haar and native PHOG together
−0.09 / +0.21; −0.48 / −0.24; cell medians (the median commutes with the noise's clip, so a cell's median
is not shrunk towards 0.5 as its mean is) of the crop's 8 × 8 blocks in place of the low-pass block
−0.32 / −0.14; −0.13 / −0.77, appended −0.04 / +0.19; +0.19 / −0.02, of its 4 × 4 blocks (16 × 16,
768) appended −0.13 / −0.24; −0.11 / −0.78 (standard errors of the paired means 0.1–0.6). No variant
moved a point by more than the ~0.5 a changed stump sequence moves by itself (session 12). The two
best run on 3401/3402 (base 92.34 / 91.61, true-label retraining 92.46 / 92.01): native PHOG at 32 px
−0.25 / +0.28 ± 0.07 (5 of 5 folds up at 100 %); +0.05 / +0.50, the 8 × 8 medians appended −0.17 / −0.25;
−0.14 / −0.17. Native PHOG is the only one up at 100 % on both pairs (+0.24 / +0.28), not landed: a
quarter of a point would not lift 3101/3102's 89.1 % to 90, it is down at 80 % on 3401/3402, and it
needs the ROI at camera resolution, which the pipeline does not keep (it stores the 64 px crop; the
same PHOG from that crop is −0.17 / +0.06 on 3201/3202). 3101/3102 was not run. The coarse picture in any of these forms (area grids from the crop or
the native ROI, their histograms, gradient and Haar blocks on it, cell medians) carries what the
pyramid's low-pass block and ``box_size`` carry already; with the PCA, DCT, LDA and coarse-layout
blocks of sessions 10–18 that leaves the per-crop features at their bound under Fig. 8's noise.

Speed: per-pixel work is batched over ROIs (colour conversions of ROIs stacked into one
image, Haar sums as one sparse product with the integral images, histograms by one
``bincount``). Two blocks are computed for the whole batch by hand rather than by a library
call per ROI, and the tests check they equal the library: the steerable pyramid (FFTs with the
frequency masks pyrtools builds for the ROI size, taken once from one pyrtools pyramid; if
those pyrtools internals are missing it falls back on one pyrtools call per ROI) and PHOG
(equal to ``skimage.feature.hog`` per level). Calling the libraries per 64 × 64 ROI cost
~2 ms each, mostly set-up. Large batches are split across processes with joblib (BLAS limited
to one thread each).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import scipy.sparse as sp
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

log = logging.getLogger(__name__)

PYR_HEIGHT = 3
PYR_ORDER = 3
HAAR_GRIDS = (1, 2, 3, 5)
HAAR_KINDS = ("lr", "tb", "h3", "v3", "diag")
CANNY_GRID = 6
RGB_BINS = 3
HSV_BINS = 4
N_HOUGH = 6
PHOG_CELLS = (1, 2, 4)
PHOG_ORIENTATIONS = 8
SIFT_GRID = 5
SIFT_SUPPORT = 0.25
DEFAULT_N_WORDS = 160
NOISE_THRESHOLD = 0.011
NOISE_TARGET = 0.01
MAX_SMOOTH_PX = 6.0
LAYOUT_VERSION = 3
"""The feature layout computed here (1: session-3 blocks with ``pyramid_energy``; 2: with
``pyramid_lowpass``; 3: and the ``box_size`` block, 943 columns). A fitted transformer of another
layout refuses to transform."""
N_BOX = 3


def feature_blocks(n_words: int = DEFAULT_N_WORDS, size_px: int = 64) -> tuple[tuple[str, int], ...]:
    """The (name, size) of every feature block, in output order (see the module docstring);
    ``size_px`` (the ROI side) sets the low-pass block's size (192 at 64 px)."""
    n_bands = PYR_HEIGHT * (PYR_ORDER + 1) + 2
    return (
        ("pyramid_stats", n_bands * 6),
        ("pyramid_lowpass", 3 * _lowpass_side(size_px) ** 2),
        ("hist_rgb", RGB_BINS ** 3),
        ("hist_hsv", HSV_BINS ** 3),
        ("haar", len(HAAR_KINDS) * sum(g * g for g in HAAR_GRIDS)),
        ("canny_grid", CANNY_GRID * CANNY_GRID),
        ("canny_count", 1),
        ("hough_lines", N_HOUGH),
        ("sift_bow", int(n_words)),
        ("phog", PHOG_ORIENTATIONS * sum(c * c for c in PHOG_CELLS)),
        ("mser", 7),
        ("box_size", N_BOX),
    )


def block_columns(features: np.ndarray, name: str) -> np.ndarray:
    """The columns of block ``name`` (``feature_blocks``, default sizes) of (..., 943) features."""
    start = 0
    for n, size in feature_blocks():
        if n == name:
            return features[..., start:start + size]
        start += size
    raise KeyError(name)


def _lowpass_side(size_px: int, height: int = PYR_HEIGHT) -> int:
    """Side of the steerable pyramid's low-pass residual of a size_px square (pyrtools: each
    level keeps ⌈(d − 0.5) / 2⌉ frequencies)."""
    d = int(size_px)
    for _ in range(height):
        d = int(np.ceil((d - 0.5) / 2))
    return d


def feature_names(n_words: int = DEFAULT_N_WORDS, size_px: int = 64) -> list[str]:
    return [f"{name}_{i}" for name, size in feature_blocks(n_words, size_px) for i in range(size)]


# -- ROI crops with their boxes ------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RoiCrops:
    """What ``VisionFeatures`` reads: the ROI crops (each (h, w, 3) uint8 RGB, or (h, w) grey, at
    any size; the transformer resizes them to ``roi_size_px``) and their boxes in the camera image,
    ``boxes_px`` (n, 4) x0, y0, x1, y1 in pixels (``geometry.camera.RoiBox``), whose size the
    resized crop no longer tells (the ``box_size`` block)."""

    crops: tuple[np.ndarray, ...]
    boxes_px: np.ndarray

    def __post_init__(self) -> None:
        crops = tuple(self.crops)
        boxes = np.asarray(self.boxes_px, dtype=np.int64)
        if boxes.size == 0:
            boxes = boxes.reshape(0, 4)
        if boxes.ndim != 2 or boxes.shape[1] != 4:
            raise ValueError(f"RoiCrops: boxes_px must be (n, 4) x0, y0, x1, y1, got shape {boxes.shape}")
        if boxes.shape[0] != len(crops):
            raise ValueError(f"RoiCrops: {len(crops)} crops but {boxes.shape[0]} boxes")
        bad = np.flatnonzero((boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1]))
        if bad.size:
            raise ValueError(f"RoiCrops: box {bad[0]} {tuple(boxes[bad[0]].tolist())} is empty")
        boxes = boxes.copy()
        boxes.flags.writeable = False
        object.__setattr__(self, "crops", crops)
        object.__setattr__(self, "boxes_px", boxes)

    @classmethod
    def native(cls, crops: Sequence[np.ndarray]) -> RoiCrops:
        """Crops cut at camera resolution and not resized: each box is the crop's own size."""
        crops = tuple(crops)
        boxes = np.array([(0, 0, np.shape(c)[1], np.shape(c)[0]) for c in crops], dtype=np.int64).reshape(-1, 4)
        return cls(crops, boxes)

    @classmethod
    def from_samples(cls, sample_rows, index: np.ndarray) -> RoiCrops:
        """The crops and boxes of rows ``index`` of a stream's sample store (``pipeline.tables.SampleRows``:
        its ``rois(index)`` and ``roi_box``); every row must have an ROI."""
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        boxes = [sample_rows.roi_box[i] for i in index.tolist()]
        missing = [int(i) for i, b in zip(index.tolist(), boxes, strict=True) if b is None]
        if missing:
            raise ValueError(f"RoiCrops.from_samples: sample row {missing[0]} has no ROI")
        return cls(tuple(sample_rows.rois(index)), np.array(boxes, dtype=np.int64).reshape(-1, 4))

    @classmethod
    def concatenate(cls, parts: Sequence[RoiCrops]) -> RoiCrops:
        """The crops and boxes of ``parts``, in order."""
        parts = list(parts)
        boxes = np.vstack([p.boxes_px for p in parts]) if parts else np.zeros((0, 4), dtype=np.int64)
        return cls(tuple(c for p in parts for c in p.crops), boxes)

    def __len__(self) -> int:
        return len(self.crops)

    def take(self, index) -> RoiCrops:
        """The crops and boxes at positions ``index``."""
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        return RoiCrops(tuple(self.crops[i] for i in index.tolist()), self.boxes_px[index])


def box_size_features(boxes_px: np.ndarray) -> np.ndarray:
    """(n, 3) the ``box_size`` block of (n, 4) boxes x0, y0, x1, y1: log width, log height and log
    width / height in camera pixels. The crop is resized to ``roi_size_px`` before every other block,
    so only these columns carry the ROI's size (its box comes from projecting the laser segment with
    a fixed metric height, so the size is ~1 / range and the aspect the segment's width), and the
    camera noise of Fig. 8 cannot change them."""
    b = np.asarray(boxes_px, dtype=np.float64).reshape(-1, 4)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    return np.column_stack([np.log(w), np.log(h), np.log(w / h)])


def _as_roi_crops(X, where: str) -> RoiCrops:
    if isinstance(X, RoiCrops):
        return X
    raise TypeError(f"VisionFeatures.{where}: expected RoiCrops (the crops with their camera boxes, layout "
                    f"{LAYOUT_VERSION}), got {type(X).__name__}")


# -- ROI preparation -----------------------------------------------------------------------
def prepare_rois(rois: Sequence[np.ndarray], size_px: int) -> np.ndarray:
    """(n, s, s, 3) uint8: each ROI (h, w, 3) RGB (or (h, w) grey) resized to s × s."""
    out = np.zeros((len(rois), size_px, size_px, 3), dtype=np.uint8)
    for i, r in enumerate(rois):
        a = np.asarray(r)
        if a.ndim == 2:
            a = np.repeat(a[..., None], 3, axis=2)
        if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
            raise ValueError(f"ROI {i}: expected a non-empty (h, w, 3) image, got shape {a.shape}")
        if a.dtype != np.uint8:
            a = np.clip(a, 0, 255).astype(np.uint8)
        if a.shape[:2] == (size_px, size_px):
            out[i] = a
        else:
            shrink = a.shape[0] >= size_px and a.shape[1] >= size_px
            out[i] = cv2.resize(np.ascontiguousarray(a), (size_px, size_px),
                                interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return out


def _stacked(batch: np.ndarray, code: int) -> np.ndarray:
    """Per-pixel colour conversion of a whole batch as one tall image."""
    n, s = batch.shape[0], batch.shape[1]
    return cv2.cvtColor(batch.reshape(n * s, s, 3), code).reshape(n, s, s, -1)


# -- steerable pyramid ---------------------------------------------------------------------
class _BatchSteerable:
    """pyrtools' SteerablePyramidFreq (real, given height/order) applied to a batch by FFT.

    The masks and crops are pyrtools' own, taken from one pyramid of the ROI size, moved once
    into unshifted FFT order (so no fftshift per ROI) and pre-multiplied per band; the FFTs
    run in single precision (scipy.fft), which changes coefficients by ~1e-6 of their range.
    """

    def __init__(self, size_px: int, height: int = PYR_HEIGHT, order: int = PYR_ORDER) -> None:
        import pyrtools as pt

        ref = pt.pyramids.SteerablePyramidFreq(np.zeros((size_px, size_px)), height=height, order=order)
        self.height, self.n_or = height, order + 1
        phase = (-1j) ** order
        u = np.fft.ifftshift
        self.hi0 = u(np.asarray(ref._hi0mask).reshape(size_px, size_px)).astype(np.complex64)
        self.lo0 = u(np.asarray(ref._lo0mask).reshape(size_px, size_px)).astype(np.complex64)
        self.bandmasks = [[u(phase * np.asarray(a) * np.asarray(ref._himasks[i])).astype(np.complex64)
                           for a in ref._anglemasks[i]] for i in range(height)]
        self.lomasks = [u(np.asarray(m)).astype(np.complex64) for m in ref._lomasks]
        self.crops = []  # per level: unshifted row/col indices of the kept (central) frequencies
        dims = np.array([size_px, size_px])
        for _ in range(height):
            ctr = np.ceil((dims + 0.5) / 2).astype(int)
            lodims = np.ceil((dims - 0.5) / 2).astype(int)
            loctr = np.ceil((lodims + 0.5) / 2).astype(int)
            lostart = ctr - loctr
            loend = lostart + lodims
            idx = [np.fft.fftshift(np.arange(d)) for d in dims]
            rows = idx[0][lostart[0]:loend[0]][np.fft.ifftshift(np.arange(lodims[0]))]
            cols = idx[1][lostart[1]:loend[1]][np.fft.ifftshift(np.arange(lodims[1]))]
            self.crops.append((rows, cols))
            dims = lodims

    def bands(self, grey: np.ndarray) -> list[np.ndarray]:
        """Bands of a (n, s, s) batch, in pyrtools' key order: highpass, (0,0)…, lowpass."""
        from scipy import fft

        ax = (-2, -1)
        imdft = fft.fft2(grey.astype(np.float32), axes=ax)
        out = [fft.ifft2(imdft * self.hi0, axes=ax).real]
        lodft = imdft * self.lo0
        for i in range(self.height):
            for bm in self.bandmasks[i]:
                out.append(fft.ifft2(lodft * bm, axes=ax).real)
            rows, cols = self.crops[i]
            lodft = lodft[:, rows[:, None], cols[None, :]] * self.lomasks[i]
        out.append(fft.ifft2(lodft, axes=ax).real)
        return [b.astype(np.float64) for b in out]

    def lowpass(self, img: np.ndarray) -> np.ndarray:
        """The low-pass residual band alone (pyrtools' ``residual_lowpass``) of a (n, s, s) batch."""
        from scipy import fft

        ax = (-2, -1)
        lodft = fft.fft2(img.astype(np.float32), axes=ax) * self.lo0
        for i in range(self.height):
            rows, cols = self.crops[i]
            lodft = lodft[:, rows[:, None], cols[None, :]] * self.lomasks[i]
        return fft.ifft2(lodft, axes=ax).real.astype(np.float64)


def _pyrtools_bands(grey: np.ndarray) -> list[np.ndarray]:
    """Fallback: one pyrtools pyramid per ROI, bands stacked over the batch."""
    import pyrtools as pt

    per = [list(pt.pyramids.SteerablePyramidFreq(g, height=PYR_HEIGHT, order=PYR_ORDER).pyr_coeffs.values())
           for g in grey]
    return [np.stack([p[k] for p in per]) for k in range(len(per[0]))]


def _pyrtools_lowpass(img: np.ndarray) -> np.ndarray:
    """Fallback: the low-pass residual of one pyrtools pyramid per image of a (n, s, s) batch."""
    import pyrtools as pt

    return np.stack([pt.pyramids.SteerablePyramidFreq(g, height=PYR_HEIGHT, order=PYR_ORDER)
                     .pyr_coeffs["residual_lowpass"] for g in img])


def _lowpass_rgb(batch: np.ndarray, pyr) -> np.ndarray:
    """(n, 3 · l²) the low-pass residuals of R, G and B (in [0, 1]) of a (n, s, s, 3) uint8 batch."""
    n = batch.shape[0]
    rgb = batch.astype(np.float64) / 255.0
    parts = []
    for c in range(3):
        ch = rgb[..., c]
        parts.append((pyr.lowpass(ch) if pyr is not None else _pyrtools_lowpass(ch)).reshape(n, -1))
    return np.hstack(parts)


def _pyramid_features(bands: list[np.ndarray]) -> np.ndarray:
    stats = []
    for b in bands:
        flat = b.reshape(b.shape[0], -1)
        mu = flat.mean(axis=1)
        c = flat - mu[:, None]
        c2 = c * c
        var = c2.mean(axis=1)
        sd = np.sqrt(var)
        ok = sd > 1e-9
        safe = np.where(ok, sd, 1.0)
        skew = np.where(ok, np.einsum("ij,ij->i", c2, c) / flat.shape[1] / safe**3, 0.0)
        kurt = np.where(ok, np.einsum("ij,ij->i", c2, c2) / flat.shape[1] / safe**4, 0.0)
        stats.append(np.column_stack([mu, sd, skew, kurt, flat.min(axis=1), flat.max(axis=1)]))
    return np.hstack(stats)


# -- histograms ----------------------------------------------------------------------------
def _hist3d(img: np.ndarray, maxes: tuple[float, float, float], bins: int = 4) -> np.ndarray:
    """(n, bins³) normalised bins × bins × bins histograms of a (n, s, s, 3) uint8 batch
    (channel value v in bin ⌊bins · v / (max + 1)⌋; first channel most significant)."""
    n = img.shape[0]
    nb = bins ** 3
    q = np.zeros(img.shape[:3], dtype=np.int64)
    for c in range(3):
        qc = (img[..., c].astype(np.int64) * bins) // int(maxes[c] + 1)
        q = q * bins + np.clip(qc, 0, bins - 1)
    idx = q.reshape(n, -1) + (np.arange(n) * nb)[:, None]
    h = np.bincount(idx.ravel(), minlength=n * nb).reshape(n, nb).astype(np.float64)
    return h / h.sum(axis=1, keepdims=True)


# -- Haar ----------------------------------------------------------------------------------
def _haar_operator(size_px: int) -> sp.csr_matrix:
    """Sparse (n_haar, (s+1)²) map from a flattened integral image to the Haar features
    (each a difference of rectangle mean intensities)."""
    s1 = size_px + 1
    rows, cols, vals = [], [], []
    f = 0

    def rect(y0: float, x0: float, y1: float, x1: float, weight: float) -> None:
        yy0, xx0, yy1, xx1 = (int(round(v)) for v in (y0, x0, y1, x1))
        area = max(1, (yy1 - yy0) * (xx1 - xx0))
        w = weight / area
        for (yy, xx), sgn in (((yy1, xx1), 1.0), ((yy0, xx1), -1.0), ((yy1, xx0), -1.0), ((yy0, xx0), 1.0)):
            rows.append(f)
            cols.append(yy * s1 + xx)
            vals.append(sgn * w)

    for g in HAAR_GRIDS:
        step = size_px / g
        for gy in range(g):
            for gx in range(g):
                y0, x0 = gy * step, gx * step
                y1, x1 = y0 + step, x0 + step
                ym, xm = (y0 + y1) / 2, (x0 + x1) / 2
                yt, yt2 = y0 + step / 3, y0 + 2 * step / 3
                xt, xt2 = x0 + step / 3, x0 + 2 * step / 3
                for kind in HAAR_KINDS:
                    if kind == "lr":
                        rect(y0, x0, y1, xm, 1.0)
                        rect(y0, xm, y1, x1, -1.0)
                    elif kind == "tb":
                        rect(y0, x0, ym, x1, 1.0)
                        rect(ym, x0, y1, x1, -1.0)
                    elif kind == "h3":
                        rect(y0, xt, y1, xt2, 1.0)
                        rect(y0, x0, y1, xt, -0.5)
                        rect(y0, xt2, y1, x1, -0.5)
                    elif kind == "v3":
                        rect(yt, x0, yt2, x1, 1.0)
                        rect(y0, x0, yt, x1, -0.5)
                        rect(yt2, x0, y1, x1, -0.5)
                    else:
                        rect(y0, x0, ym, xm, 0.5)
                        rect(ym, xm, y1, x1, 0.5)
                        rect(y0, xm, ym, x1, -0.5)
                        rect(ym, x0, y1, xm, -0.5)
                    f += 1
    return sp.csr_matrix((vals, (rows, cols)), shape=(f, s1 * s1))


def _haar_features(grey: np.ndarray, op: sp.csr_matrix) -> np.ndarray:
    n, s, _ = grey.shape
    ii = np.zeros((n, s + 1, s + 1))
    ii[:, 1:, 1:] = grey.cumsum(axis=1).cumsum(axis=2)
    feats = (op @ ii.reshape(n, -1).T).T
    sd = grey.reshape(n, -1).std(axis=1)
    return feats / np.maximum(sd, 1e-3)[:, None]


# -- PHOG ----------------------------------------------------------------------------------
def phog_batch(grey01: np.ndarray, cells: Sequence[int] = PHOG_CELLS,
               orientations: int = PHOG_ORIENTATIONS, eps: float = 1e-5) -> np.ndarray:
    """(n, orientations · Σ c²) pyramid HOG of a (n, s, s) float batch.

    Level c is ``skimage.feature.hog(img, orientations, pixels_per_cell=(s/c, s/c),
    cells_per_block=(1, 1), block_norm="L2-Hys")``, computed here for the whole batch at once
    (the tests check it equals scikit-image): central-difference gradients (0 on the border),
    unsigned orientation in degrees binned by ``>=`` bin edges as scikit-image does, magnitudes
    averaged per cell, each cell L2-Hys normalised. Coarser cells average the finest ones.
    """
    n, s, _ = grey01.shape
    g_row = np.zeros_like(grey01)
    g_col = np.zeros_like(grey01)
    g_row[:, 1:-1, :] = grey01[:, 2:, :] - grey01[:, :-2, :]
    g_col[:, :, 1:-1] = grey01[:, :, 2:] - grey01[:, :, :-2]
    mag = np.hypot(g_col, g_row)
    ori = np.rad2deg(np.arctan2(g_row, g_col)) % 180
    width = 180.0 / orientations
    b = np.zeros(ori.shape, dtype=np.int64)
    for i in range(1, orientations):
        b += ori >= width * i
    finest = max(cells)
    if s % finest:
        raise ValueError(f"ROI side {s} not divisible by {finest} cells")
    cp = s // finest
    rows = np.arange(s) // cp
    cell_id = (rows[:, None] * finest + rows[None, :])  # (s, s) finest cell of each pixel
    idx = (np.arange(n)[:, None, None] * finest * finest + cell_id[None]) * orientations + b
    fine = np.bincount(idx.ravel(), weights=mag.ravel(), minlength=n * finest * finest * orientations)
    fine = fine.reshape(n, finest, finest, orientations) / (cp * cp)
    out = []
    for c in cells:
        k = finest // c
        h = fine.reshape(n, c, k, c, k, orientations).mean(axis=(2, 4))
        v = h / np.sqrt((h * h).sum(axis=3, keepdims=True) + eps**2)
        v = np.minimum(v, 0.2)
        v = v / np.sqrt((v * v).sum(axis=3, keepdims=True) + eps**2)
        out.append(v.reshape(n, -1))
    return np.hstack(out)


# -- per-ROI OpenCV / scikit-image parts ---------------------------------------------------
def _grid_keypoints(size_px: int) -> list:
    step = size_px / SIFT_GRID
    return [cv2.KeyPoint(float((i + 0.5) * step), float((j + 0.5) * step), size_px * SIFT_SUPPORT)
            for j in range(SIFT_GRID) for i in range(SIFT_GRID)]


def _dense_sift(grey8: np.ndarray) -> np.ndarray:
    """(n, 25, 128) float32 dense SIFT descriptors, computed on the ROI at half size (keypoint
    support = a quarter of the ROI side, as 16 px at 64 px): OpenCV's SIFT cost is mostly its
    scale-space set-up, which halving the image halves."""
    sift = cv2.SIFT_create()
    half = max(16, grey8.shape[1] // 2)
    kps = _grid_keypoints(half)
    out = np.zeros((grey8.shape[0], len(kps), 128), dtype=np.float32)
    for i, g in enumerate(grey8):
        if g.shape[0] != half:
            g = cv2.resize(g, (half, half), interpolation=cv2.INTER_AREA)
        _, d = sift.compute(g, kps)
        if d is not None and d.shape[0] == len(kps):
            out[i] = d
    return out


def _per_roi_features(grey8: np.ndarray) -> np.ndarray:
    """Canny grid + count, Hough lines and MSER for a (n, s, s) uint8 grey batch."""
    n, s, _ = grey8.shape
    n_out = CANNY_GRID * CANNY_GRID + 1 + N_HOUGH + 7
    out = np.zeros((n, n_out))
    mser = cv2.MSER_create(5, max(8, s * s // 400), s * s // 2)
    cell_1d = (np.arange(s) * CANNY_GRID) // s
    cell_id = (cell_1d[:, None] * CANNY_GRID + cell_1d[None, :]).ravel()
    cell_px = np.bincount(cell_id, minlength=CANNY_GRID**2).astype(np.float64)
    min_line = max(4, int(0.3 * s))
    for i in range(n):
        g = grey8[i]
        col = 0
        edges = cv2.Canny(g, 50, 150) > 0
        out[i, col:col + CANNY_GRID**2] = np.bincount(cell_id, weights=edges.ravel(),
                                                      minlength=CANNY_GRID**2) / cell_px
        col += CANNY_GRID**2
        out[i, col] = edges.mean()
        col += 1
        lines = cv2.HoughLinesP(edges.astype(np.uint8) * 255, 1, np.pi / 180, threshold=max(8, s // 4),
                                minLineLength=min_line, maxLineGap=2)
        if lines is not None and len(lines):
            seg = lines.reshape(-1, 4).astype(np.float64)
            ang = np.mod(np.arctan2(seg[:, 3] - seg[:, 1], seg[:, 2] - seg[:, 0]), np.pi)
            b = np.floor(np.mod(ang + np.pi / 8, np.pi) / (np.pi / 4)).astype(int) % 4
            out[i, col] = seg.shape[0]
            out[i, col + 1:col + 5] = np.bincount(b, minlength=4)
            out[i, col + 5] = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]).mean() / s
        col += N_HOUGH
        regions, boxes = mser.detectRegions(g)
        if len(regions):
            areas = np.array([len(r) for r in regions], dtype=np.float64) / (s * s)
            bx = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
            aspect = np.minimum(bx[:, 2], bx[:, 3]) / np.maximum(np.maximum(bx[:, 2], bx[:, 3]), 1.0)
            cover = np.zeros(s * s, dtype=bool)
            allpts = np.concatenate(regions).reshape(-1, 2)
            cover[allpts[:, 1] * s + allpts[:, 0]] = True
            out[i, col:col + 7] = (len(regions), areas.mean(), areas.std(), areas.min(), areas.max(),
                                   aspect.mean(), cover.mean())
    return out


# -- noise-adaptive smoothing -------------------------------------------------------------
def _half_res_noise(img: np.ndarray) -> np.ndarray:
    """(n,) robust noise std of a (n, s, s) float batch, measured on 2 × 2 block means:
    1.4826 · median |r| / 6, with r the 3 × 3 residual of Immerkær (1996)
    [[1, −2, 1], [−2, 4, −2], [1, −2, 1]] (zero on planes and ramps, L2 norm 6; the median
    ignores the few pixels on edges). White noise of std σ per pixel measures σ / 2."""
    n, s = img.shape[0], img.shape[1]
    h = (s // 2) * 2
    g2 = img[:, :h, :h].reshape(n, h // 2, 2, h // 2, 2).mean(axis=(2, 4))
    r = (g2[:, :-2, :-2] - 2 * g2[:, :-2, 1:-1] + g2[:, :-2, 2:]
         - 2 * g2[:, 1:-1, :-2] + 4 * g2[:, 1:-1, 1:-1] - 2 * g2[:, 1:-1, 2:]
         + g2[:, 2:, :-2] - 2 * g2[:, 2:, 1:-1] + g2[:, 2:, 2:])
    return 1.4826 * np.median(np.abs(r.reshape(n, -1)), axis=1) / 6.0


def noise_level(batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(grey, colour), each (n,): the noise of a (n, s, s, 3) uint8 RGB batch, measured at half
    resolution (``_half_res_noise``), on the grey image (ITU-R 601 luma in [0, 1]) and on the two
    opponent colour channels (R − G) / √2 and (R + G − 2B) / √6 (root sum of squares).

    Half resolution because the pipeline enlarges small ROIs to the ROI size, which spreads
    their noise over neighbouring pixels (then invisible to a 3 × 3 residual); 2 × 2 means make
    it white again. The colour level tells noise from texture: scene texture is mostly the same
    in R, G and B and cancels in the opponent channels, while independent noise per channel
    (Fig. 8's corruption, a camera's colour noise) does not."""
    rgb = batch.astype(np.float64) / 255.0
    grey = _stacked(batch, cv2.COLOR_RGB2GRAY)[..., 0].astype(np.float64) / 255.0
    c1 = (rgb[..., 0] - rgb[..., 1]) / np.sqrt(2.0)
    c2 = (rgb[..., 0] + rgb[..., 1] - 2.0 * rgb[..., 2]) / np.sqrt(6.0)
    return _half_res_noise(grey), np.hypot(_half_res_noise(c1), _half_res_noise(c2))


def smoothing_sigma_px(grey_noise: np.ndarray, colour_noise: np.ndarray, threshold: float = NOISE_THRESHOLD,
                       target: float = NOISE_TARGET, max_px: float = MAX_SMOOTH_PX) -> np.ndarray:
    """(n,) the Gaussian blur (std in ROI pixels; 0 = none) for measured noise levels
    (``noise_level``): none when the colour noise is at or below ``threshold``; else the blur
    that brings white grey noise of the measured level down to ``target`` (a Gaussian of std t
    half-resolution pixels divides white noise by 2 √π t, so t = σ̂ / (2 √π target), i.e.
    σ̂ / (√π target) ROI pixels), at most ``max_px``."""
    grey_noise = np.asarray(grey_noise, dtype=np.float64)
    sig = np.minimum(float(max_px), grey_noise / (np.sqrt(np.pi) * float(target)))
    return np.where(np.asarray(colour_noise, dtype=np.float64) > float(threshold), sig, 0.0)


def smooth_noisy(batch: np.ndarray, threshold: float = NOISE_THRESHOLD, target: float = NOISE_TARGET,
                 max_px: float = MAX_SMOOTH_PX) -> tuple[np.ndarray, np.ndarray]:
    """The batch with every noisy ROI blurred (``smoothing_sigma_px``, ``cv2.GaussianBlur`` on the
    three channels, reflected border), and the blur per ROI. A fixed, label-free step, the same for
    every ROI: clean camera ROIs measure below the threshold and are returned unchanged."""
    sig = smoothing_sigma_px(*noise_level(batch), threshold, target, max_px)
    out = batch
    todo = np.flatnonzero(sig > 0)
    if todo.size:
        out = batch.copy()
        for i in todo:
            out[i] = cv2.GaussianBlur(batch[i], (0, 0), float(sig[i]))
    return out, sig


# -- the transformer -----------------------------------------------------------------------
class VisionFeatures(TransformerMixin, BaseEstimator):
    """ROIs (``RoiCrops``: the crops and their boxes in the camera image) → (n, 943) float features
    (see module docstring): 940 of the crop resized to ``roi_size_px``, then the box's size (3).

    ``fit`` learns the SIFT visual vocabulary (MiniBatchKMeans with ``n_words`` words on at most
    ``max_descriptors`` dense descriptors of the training ROIs; with fewer descriptors than
    words the vocabulary is smaller and the missing word columns stay 0). ``transform`` runs
    on ``n_jobs`` processes when there are at least ``parallel_min_rois`` ROIs. ``layout`` is
    the feature layout the parameters were saved with (``LAYOUT_VERSION``): a transformer
    restored from a model folder of another layout raises ValueError instead of computing
    features its classifier was not trained on.
    """

    def __init__(self, roi_size_px: int = 64, n_words: int = DEFAULT_N_WORDS, max_descriptors: int = 20000,
                 n_jobs: int = 2, parallel_min_rois: int = 400, random_state: int | None = 0,
                 layout: int = LAYOUT_VERSION, denoise: bool = False, noise_threshold: float = NOISE_THRESHOLD,
                 noise_target: float = NOISE_TARGET) -> None:
        self.roi_size_px = roi_size_px
        self.n_words = n_words
        self.max_descriptors = max_descriptors
        self.n_jobs = n_jobs
        self.parallel_min_rois = parallel_min_rois
        self.random_state = random_state
        self.layout = layout
        self.denoise = denoise
        self.noise_threshold = noise_threshold
        self.noise_target = noise_target

    @classmethod
    def from_config(cls, samples_cfg, random_state: int | None = 0) -> VisionFeatures:
        """From a ``SamplesConfig`` section."""
        return cls(roi_size_px=samples_cfg.roi_size_px, n_words=samples_cfg.sift_words,
                   n_jobs=samples_cfg.vision_n_jobs, random_state=random_state,
                   denoise=getattr(samples_cfg, "vision_denoise", False),
                   noise_threshold=getattr(samples_cfg, "vision_noise_threshold", NOISE_THRESHOLD),
                   noise_target=getattr(samples_cfg, "vision_noise_target", NOISE_TARGET))

    @property
    def n_features_out(self) -> int:
        return sum(size for _, size in feature_blocks(self.n_words, self.roi_size_px))

    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        return np.asarray(feature_names(self.n_words, self.roi_size_px), dtype=object)

    def _check_layout(self) -> None:
        if self.layout != LAYOUT_VERSION:
            raise ValueError(f"vision features of layout {self.layout}; this version computes layout "
                             f"{LAYOUT_VERSION}: retrain the model")

    def fit(self, rois: RoiCrops, y=None):
        from sklearn.cluster import MiniBatchKMeans

        self._check_layout()
        rois = _as_roi_crops(rois, "fit").crops
        s = int(self.roi_size_px)
        if s < 32 or s % 8 != 0:  # 3 pyramid levels need 32 px; grids need multiples of 8
            raise ValueError(f"roi_size_px must be a multiple of 8 and >= 32, got {self.roi_size_px}")
        batch = _maybe_smooth(prepare_rois(list(rois), s), self._params())
        grey8 = _stacked(batch, cv2.COLOR_RGB2GRAY)[..., 0]
        desc = _dense_sift(grey8).reshape(-1, 128).astype(np.float64)
        desc = desc[desc.any(axis=1)]  # blank patches carry no appearance
        rng = np.random.default_rng(self.random_state)
        if desc.shape[0] > self.max_descriptors:
            desc = desc[rng.choice(desc.shape[0], self.max_descriptors, replace=False)]
        k = int(min(self.n_words, desc.shape[0]))
        if k >= 1:
            from threadpoolctl import threadpool_limits

            km = MiniBatchKMeans(n_clusters=k, random_state=self.random_state, n_init=3,
                                 batch_size=min(2048, max(256, desc.shape[0])))
            with threadpool_limits(1):  # small BLAS calls: threads only add overhead here
                km.fit(desc)
            words = km.cluster_centers_
        else:
            words = np.zeros((0, 128))
        self.vocabulary_ = words
        self.n_features_out_ = self.n_features_out
        return self

    def transform(self, rois: RoiCrops) -> np.ndarray:
        check_is_fitted(self, "vocabulary_")
        self._check_layout()
        X = _as_roi_crops(rois, "transform")
        rois = list(X.crops)
        n = len(rois)
        if n == 0:
            return np.zeros((0, self.n_features_out_))
        if self.n_jobs and self.n_jobs > 1 and n >= self.parallel_min_rois:
            from joblib import Parallel, delayed

            chunks = np.array_split(np.arange(n), int(self.n_jobs))
            parts = Parallel(n_jobs=int(self.n_jobs))(
                delayed(_transform_worker)(self._params(), self.vocabulary_, [rois[i] for i in c])
                for c in chunks if len(c))
            image = np.vstack(parts)
        else:
            image = _extract(self._params(), self.vocabulary_, rois)
        return np.hstack([image, box_size_features(X.boxes_px)])

    def _params(self) -> dict:
        return {"roi_size_px": int(self.roi_size_px), "n_words": int(self.n_words), "denoise": bool(self.denoise),
                "noise_threshold": float(self.noise_threshold), "noise_target": float(self.noise_target)}


def _maybe_smooth(batch: np.ndarray, params: dict) -> np.ndarray:
    if not params.get("denoise"):
        return batch
    return smooth_noisy(batch, params["noise_threshold"], params["noise_target"])[0]


def _transform_worker(params: dict, vocabulary: np.ndarray, rois: list) -> np.ndarray:
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    with threadpool_limits(1):
        return _extract(params, vocabulary, rois)


_CACHE: dict[tuple[str, int], object] = {}


def _cached(kind: str, size: int):
    key = (kind, size)
    if key not in _CACHE:
        if kind == "pyr":
            try:
                _CACHE[key] = _BatchSteerable(size)
            except (AttributeError, IndexError, ValueError) as e:  # pyrtools internals changed
                log.warning("batched steerable pyramid unavailable (%s); using pyrtools per ROI", e)
                _CACHE[key] = None
        else:
            _CACHE[key] = _haar_operator(size)
    return _CACHE[key]


def _extract(params: dict, vocabulary: np.ndarray, rois: list, chunk: int = 256) -> np.ndarray:
    """The features of a list of ROIs, in chunks to bound memory."""
    s = params["roi_size_px"]
    parts = []
    for start in range(0, len(rois), chunk):
        batch = _maybe_smooth(prepare_rois(rois[start:start + chunk], s), params)
        parts.append(_extract_batch(batch, vocabulary, params["n_words"]))
    return np.vstack(parts)


def _extract_batch(batch: np.ndarray, vocabulary: np.ndarray, n_words: int) -> np.ndarray:
    n, s = batch.shape[0], batch.shape[1]
    grey8 = _stacked(batch, cv2.COLOR_RGB2GRAY)[..., 0]
    grey = grey8.astype(np.float64) / 255.0
    pyr = _cached("pyr", s)
    bands = pyr.bands(grey) if pyr is not None else _pyrtools_bands(grey)
    pstats = _pyramid_features(bands)
    plow = _lowpass_rgb(batch, pyr)
    hsv = _stacked(batch, cv2.COLOR_RGB2HSV)
    h_rgb = _hist3d(batch, (255, 255, 255), RGB_BINS)
    h_hsv = _hist3d(hsv, (179, 255, 255), HSV_BINS)
    haar = _haar_features(grey, _cached("haar", s))
    per = _per_roi_features(grey8)
    n_canny = CANNY_GRID * CANNY_GRID + 1 + N_HOUGH
    bow = np.zeros((n, n_words))
    if vocabulary.shape[0]:
        desc = _dense_sift(grey8).astype(np.float64)
        flat = desc.reshape(-1, 128)
        d2 = (flat**2).sum(1)[:, None] - 2.0 * flat @ vocabulary.T + (vocabulary**2).sum(1)[None, :]
        word = np.argmin(d2, axis=1).reshape(n, -1)
        has = desc.any(axis=2)
        idx = (word + (np.arange(n) * n_words)[:, None])[has]
        counts = np.bincount(idx, minlength=n * n_words).reshape(n, n_words).astype(np.float64)
        bow = counts / desc.shape[1]
    phog = phog_batch(grey)
    out = np.hstack([pstats, plow, h_rgb, h_hsv, haar, per[:, :n_canny], bow, phog, per[:, n_canny:]])
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
