#pragma once
// A shape model with the template and skinning weights it was built on: what posture
// correction, fitting and registration of a new scan need. `model build --template
// --weights` stores both inside the model file; options can override them.
#include <string>

#include "model/hand_template.h"
#include "model/model_file.h"
#include "model/skinning.h"

namespace hs::station {

struct ModelBundle {
  model::ModelFile file;
  model::HandTemplate hand_template;
  model::SkinningWeights weights;
};

// Template and weights from `template_dir` / `weights_path` when given, else from the
// model file's sections. InputError naming the file for a missing section, or for a
// template or weights that do not belong to the model.
ModelBundle LoadModelBundle(const std::string& model_path, const std::string& template_dir = "",
                            const std::string& weights_path = "");

}  // namespace hs::station
