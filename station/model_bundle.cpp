#include "station/model_bundle.h"

#include <cstdint>
#include <vector>

#include "core/error.h"

namespace hs::station {

ModelBundle LoadModelBundle(const std::string& model_path, const std::string& template_dir, const std::string& weights_path) {
  ModelBundle b;
  b.file = model::ReadModelFile(model_path);
  auto section_text = [&](const std::string& name) {
    const model::ModelSection* s = b.file.FindSection(name);
    if (!s)
      throw InputError(Concat(model_path, ": has no '", name, "' section; pass --template and --weights (or rebuild the ",
                              "model with 'model build --template FOLDER --weights FILE')"));
    return std::string(s->data.begin(), s->data.end());
  };
  b.hand_template = template_dir.empty()
                        ? model::ParseHandTemplate(section_text("template_json"), section_text("template_ply"), model_path)
                        : model::ReadHandTemplate(template_dir);
  if (b.hand_template.id != b.file.template_id)
    throw InputError(Concat(model_path, ": built on template ", b.file.template_id, ", not on template ", b.hand_template.id));
  if (!weights_path.empty()) {
    b.weights = model::ReadSkinningWeights(weights_path);
  } else {
    const std::string bytes = section_text("skinning_weights");
    b.weights = model::ParseSkinningWeights(std::vector<std::uint8_t>(bytes.begin(), bytes.end()),
                                            model_path + " (skinning_weights)");
  }
  if (b.weights.template_id != b.hand_template.id)
    throw InputError(Concat(weights_path.empty() ? model_path : weights_path, ": skinning weights of template ",
                            b.weights.template_id, ", not of template ", b.hand_template.id));
  return b;
}

}  // namespace hs::station
