#!/usr/bin/env bash
# The main job on the built-in defaults, on a fresh machine: install packages,
# build, then run the simulated chain and print where the results are.
#
#   1. simulate 59 training subjects (standard posture preset, 47:12 male:female)
#   2. compute the template's bounded biharmonic skinning weights
#   3. correct every training hand to the template posture (LBS + BBW)
#   4. build the posture-invariant PCA model and, for comparison, one without correction
#   5. scan a new hand on the simulated 50-camera rig as one session (`handstation scan`):
#      capture, quality gate, reconstruction (COLMAP + dense stereo + PCL), registration of
#      the template, posture correction, fit of 20 components, posture restored,
#      measurements, every stage against the simulator's truth, exports and the report
#   6. the same new hand in template topology (the simulator's exact correspondence):
#      the model's own error without the scan and registration in between, and the model
#      built without posture correction for comparison
#
# Outputs: out/ (HS_OUT=folder); the report: out/session/export/report.html (and .pdf).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_UNITY_BUILD=ON -DCMAKE_UNITY_BUILD_BATCH_SIZE=8 > /dev/null
cmake --build build --parallel "$(nproc)" --target handstation
hs=build/bin/handstation
out="${HS_OUT:-out}"
mkdir -p "$out"
start=$(date +%s)

$hs sim population --count 59 --seed 1 --out "$out/population"
template="$out/population/template"
$hs model skinning-weights --template "$template" --out "$out/skinning_weights.bbw" --report "$out/skinning_weights.json"
for subject in "$out"/population/subject_*/; do
  $hs model correct-posture --template "$template" --weights "$out/skinning_weights.bbw" \
    --in "$subject/posed.ply" --out "$subject/corrected.ply" --report "$subject/corrected.json" > /dev/null
done
$hs model build --method pca --in "$out/population" --filter corrected.ply --template "$template" \
  --weights "$out/skinning_weights.bbw" --out "$out/model_pca.hsm" --report "$out/model_pca.json"
$hs model build --method pca --in "$out/population" --filter posed.ply --template "$template" \
  --out "$out/model_pca_without_posture_correction.hsm" --report "$out/model_pca_without_posture_correction.json"

# A new hand, not in the training set, scanned on the simulated rig: the whole chain.
rm -rf "$out/session"
$hs scan --session "$out/session" --model "$out/model_pca.hsm" --patient SIM-1001 --sim-seed 1001

# The same hand in template topology: correct its posture, fit 20 components, restore the posture.
$hs sim population --count 1 --seed 1001 --out "$out/new_scan" --template "$template"
new="$out/new_scan/subject_000"
$hs model fit-posed --model "$out/model_pca.hsm" --in "$new/posed.ply" --components 20 --out-standard "$new/fitted_standard.ply" --out "$new/fitted_restored.ply" \
  --report "$new/fit.json"
# The same hand fitted by the model built without posture correction.
$hs model fit --model "$out/model_pca_without_posture_correction.hsm" --in "$new/posed.ply" --components 20 \
  --out "$new/fitted_without_posture_correction.ply" --report "$new/fit_without_posture_correction.json" \
  --template "$template" > /dev/null
# Against the simulator's ground truth.
$hs mesh compare "$new/fitted_standard.ply" "$new/standard.ply" --align \
  --label "fitted model (standard posture) vs the subject's true standard-posture mesh" --json "$new/compare_standard.json" > /dev/null
$hs mesh compare "$new/fitted_restored.ply" "$new/posed.ply" \
  --label "fitted model restored to the scan posture vs the true posed hand" --json "$new/compare_restored.json" > /dev/null
echo "main job done in $(( $(date +%s) - start )) s; results in $out/"
echo "  report: $out/session/export/report.html"
for f in "$out/session/evaluate/evaluation.json" "$new/fit.json" "$new/fit_without_posture_correction.json" "$new/compare_standard.json" "$new/compare_restored.json"; do
  echo "  $f"
done
