// handstation sim ...: synthetic hands with ground truth.
#include <filesystem>
#include <iostream>
#include <memory>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "model/hand_template.h"
#include "sim/render_preview.h"
#include "sim/subject_generator.h"
#include "sim/template_builder.h"
#include "station/commands.h"
#include "station/data_paths.h"

namespace hs::station {

namespace fs = std::filesystem;

namespace {

struct TemplateArgs {
  std::string out = "out/template";
  double edge = 1.37;
  double grid = 1.0;
};

struct PopulationArgs {
  int count = 59;
  std::uint64_t seed = 1;
  std::string out = "out/population";
  std::string template_dir;
  std::string preset = "standard";
  double left_fraction = 0;
  bool no_scan = false;
  bool clean_scans = false;
  double hand_length = 0;
};

struct RenderArgs {
  std::vector<std::string> inputs;
  std::string template_dir;
  std::string out = "out/preview.png";
  std::string view = "dorsal";
  int width = 360, height = 480, columns = 4;
};

sim::PreviewOptions ViewOptions(const std::string& view, int width, int height) {
  sim::PreviewOptions o;
  o.width = width;
  o.height = height;
  if (view == "dorsal") {
    o.view_direction = {0, 0, 1};  // looking from the back of the hand towards the palm
  } else if (view == "palmar") {
    o.view_direction = {0, 0, -1};
  } else if (view == "radial") {
    o.view_direction = {-1, 0, 0};
  } else {
    throw InputError(Concat("unknown view '", view, "' (dorsal, palmar or radial)"));
  }
  return o;
}

}  // namespace

// station/commands_sim_capture.cpp
void RegisterSimCaptureCommand(CLI::App& sim);

void RegisterSimCommands(CLI::App& app) {
  CLI::App* sim = app.add_subcommand("sim", "synthetic hands with exact ground truth");
  sim->require_subcommand(1);

  auto targs = std::make_shared<TemplateArgs>();
  CLI::App* tmpl = sim->add_subcommand("template", "build the template hand (mean hand, standard posture, 16 parts)");
  tmpl->add_option("--out", targs->out, "output folder")->capture_default_str();
  tmpl->add_option("--edge-length", targs->edge, "target edge length, mm (1.37 gives ~33k vertices)")
      ->capture_default_str()->check(CLI::Range(0.5, 10.0));
  tmpl->add_option("--grid", targs->grid, "isosurface grid spacing, mm")->capture_default_str()->check(CLI::Range(0.3, 5.0));
  tmpl->callback([targs] {
    sim::TemplateOptions options;
    options.target_edge_length = targs->edge;
    options.grid_spacing = targs->grid;
    const model::HandTemplate t = sim::BuildTemplate(options);
    model::WriteHandTemplate(targs->out, t);
    std::cout << "template " << t.id << ": " << t.mesh.NumVertices() << " vertices, " << t.mesh.NumFaces()
              << " faces -> " << targs->out << "\n";
  });

  auto pargs = std::make_shared<PopulationArgs>();
  CLI::App* pop = sim->add_subcommand("population", "generate synthetic subjects with ground truth");
  pop->add_option("--count", pargs->count, "number of subjects")->capture_default_str()->check(CLI::Range(1, 100000));
  pop->add_option("--seed", pargs->seed, "random seed")->capture_default_str();
  pop->add_option("--out", pargs->out, "output folder")->capture_default_str();
  pop->add_option("--template", pargs->template_dir, "template folder (default: the built-in one, built on first use)");
  pop->add_option("--preset", pargs->preset, "posture preset: standard, wide, relaxed, adducted, pointing or pinching (docs/SIMULATOR.md)")
      ->capture_default_str();
  pop->add_option("--hand-length", pargs->hand_length, "scale every subject to this hand length, mm (0: as sampled)")
      ->capture_default_str()->check(CLI::Range(0.0, 260.0));
  pop->add_option("--left-fraction", pargs->left_fraction, "fraction of left hands (mirrored)")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  pop->add_flag("--no-scan", pargs->no_scan, "skip the scan-like meshes");
  pop->add_flag("--clean-scans", pargs->clean_scans, "scan-like meshes without artefacts");
  pop->callback([pargs] {
    sim::SubjectOptions options;
    options.preset = sim::ParsePosturePreset(pargs->preset);
    options.left_hand_fraction = pargs->left_fraction;
    options.hand_length = pargs->hand_length;
    options.write_scan = !pargs->no_scan;
    if (pargs->clean_scans) options.artefacts = sim::ScanArtefactOptions::None();
    const model::HandTemplate t = LoadTemplateOrBuild(pargs->template_dir);
    const sim::SubjectGenerator generator(t, options);
    const sim::PopulationSummary summary = sim::WritePopulation(generator, pargs->count, pargs->seed, pargs->out);
    std::cout << summary.count << " subjects (" << pargs->preset << " posture) in " << summary.seconds << " s -> "
              << (fs::path(pargs->out) / "population.json").string() << "\n";
  });

  auto rargs = std::make_shared<RenderArgs>();
  CLI::App* render = sim->add_subcommand("render", "render meshes to a PNG mosaic");
  render->add_option("inputs", rargs->inputs, "mesh files (PLY/OBJ/STL)")->required();
  render->add_option("--template", rargs->template_dir, "colour template-topology meshes by part");
  render->add_option("--out", rargs->out, "PNG file")->capture_default_str();
  render->add_option("--view", rargs->view, "dorsal, palmar or radial")->capture_default_str();
  render->add_option("--width", rargs->width)->capture_default_str()->check(CLI::Range(16, 4096));
  render->add_option("--height", rargs->height)->capture_default_str()->check(CLI::Range(16, 4096));
  render->add_option("--columns", rargs->columns)->capture_default_str()->check(CLI::Range(1, 64));
  render->callback([rargs] {
    std::vector<int> labels;
    if (!rargs->template_dir.empty()) labels = model::ReadHandTemplate(rargs->template_dir).mesh.labels;
    std::vector<cv::Mat> images;
    for (const std::string& input : rargs->inputs) {
      const TriangleMesh mesh = ReadMesh(input);
      std::vector<cv::Vec3b> colors;
      if (labels.size() == static_cast<size_t>(mesh.NumVertices())) colors = sim::PartColors(labels);
      images.push_back(sim::RenderPreview(mesh, ViewOptions(rargs->view, rargs->width, rargs->height), colors));
    }
    sim::WriteMosaic(rargs->out, images, std::min<int>(rargs->columns, images.size()));
    std::cout << "rendered " << images.size() << " meshes -> " << rargs->out << "\n";
  });

  RegisterSimCaptureCommand(*sim);
}

}  // namespace hs::station
