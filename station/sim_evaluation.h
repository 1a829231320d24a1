#pragma once
// Checks of the chain's outputs against the simulated rig's ground truth
// (<set>.truth, sim/rig_truth.h): the subject the rig imaged is regenerated from the
// seeds the truth records, in the rig frame.
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/mesh.h"
#include "model/hand_template.h"
#include "reconstruct/scan_accuracy.h"
#include "sim/rig_truth.h"
#include "sim/subject_generator.h"

namespace hs::station {

struct SimulatedSubjectTruth {
  TriangleMesh posed;     // template topology, rig frame (the captured posture, at rest)
  TriangleMesh standard;  // template topology, hand frame, template posture
  sim::JointMatrix joints;  // of `posed`, rig frame (16 joints, 5 fingertips)
  bool left = false;
  double consistency_mm = 0;  // mean distance of `posed` to the rendered hand (truth.hand): the check of the mapping
};

// InputError when the truth's template differs (subject regenerated on `hand_template`
// lands off the rendered surface by more than 1 mm on average).
SimulatedSubjectTruth RegenerateSubject(const sim::RigTruth& truth, const model::HandTemplate& hand_template);

// Every stage of a scan session (station/scan_session.h) against the truth beside its
// capture set: the scan, the registration (per-vertex correspondence, joints), the fitted
// model in the scan posture and in the standard posture, the measurements.
nlohmann::json EvaluateSessionAgainstTruth(const std::filesystem::path& session_folder,
                                           const model::HandTemplate& hand_template);

// Accuracy of a scan against the rendered hand, distal of the true wrist plane.
reconstruct::ScanAccuracy EvaluateScanAgainstTruth(const TriangleMesh& scan, const sim::RigTruth& truth);

}  // namespace hs::station
