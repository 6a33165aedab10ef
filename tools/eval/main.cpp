// i2p-eval: runs one registration engine over a dataset through the KITTI protocol and prints the paper's
// table row (RTE, RRE mean +- std, Acc) with the engine's latency.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "i2p/engines/geometric_engine.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/tools/cli.hpp"

namespace {

int fail(const i2p::Error& e) {
  std::fprintf(stderr, "i2p-eval: %s: %s\n", i2p::to_string(e.code), e.message.c_str());
  return e.code == i2p::ErrorCode::kInvalidArgument ? 2 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Evaluate a registration engine on the image-to-point-cloud protocol (paper's table row)"};
  std::string engine_name = "geometric", checkpoint, data = "kitti", root, frames, sequences,
              prior = "simulated";
  std::string prior_level = "default", confidence_kind = "uncertainty", json_path, csv_path, crop = "centre";
  std::uint64_t seed = 0;
  int count = 0, perturbations = 1, threads = 1, batch = 1;
  bool no_progress = false;
  i2p::data::ProtocolSettings protocol;  // the options below write here; the dataset's defaults fill the rest
  i2p::data::NuscenesOptions nuscenes;
  std::string scenes;
  std::string names;
  for (const auto& n : i2p::engines::engine_names()) names += (names.empty() ? "" : ", ") + n;

  app.add_option("--engine", engine_name, "registration engine (" + names + ")")->capture_default_str();
  app.add_option("--checkpoint", checkpoint,
                 "weights for learned engines (dpa: a checkpoint written by i2p-train)");
  bool ransac_pnp = false;
  std::vector<std::string> engine_settings;
  bool init_truth = false;
  app.add_flag("--init-from-truth", init_truth,
               "diagnostic: give the engine the true pose as its initial guess (measures refinement bias, "
               "not the protocol)");
  app.add_option("--set", engine_settings,
                 "engine setting key=value (repeatable; geometric: a GeometricSettings field; dpa: "
                 "accept=better|always)");
  app.add_flag("--ransac-pnp", ransac_pnp,
               "dpa: final pose by OpenCV solvePnPRansac (EPnP) on the network's correspondences");
  app.add_option("--data", data,
                 "dataset kind: kitti (object or odometry layout), nuscenes (the devkit layout) or synthetic")
      ->capture_default_str();
  app.add_option("--root", root,
                 "kitti: folder holding training/ or sequences/; nuscenes: folder holding <version>/, "
                 "samples/, sweeps/");
  app.add_option("--version", nuscenes.version,
                 "nuscenes: the tables' folder (v1.0-mini, v1.0-trainval, v1.0-test)")
      ->capture_default_str();
  app.add_option("--scenes", scenes, "nuscenes: comma-separated scene names (default: all)");
  app.add_option("--camera", nuscenes.camera, "nuscenes: camera channel")->capture_default_str();
  app.add_option("--sweeps", nuscenes.sweeps,
                 "nuscenes: LiDAR sweeps merged per sample (1 = the key frame only)")
      ->capture_default_str();
  app.add_option("--frames", frames,
                 "comma-separated frame ids (default: every frame found; synthetic: scene ids such as "
                 "000098; nuscenes: sample tokens)");
  app.add_option("--sequences", sequences,
                 "odometry layout: comma-separated sequences, e.g. 09,10 (default: all)");
  app.add_option("--perturbations", perturbations, "random perturbations per frame (n = frames x P)")
      ->capture_default_str();
  app.add_option("--count", count, "synthetic: number of scenes (n = count x perturbations)");
  app.add_option("--seed", seed, "seed of perturbations, point sampling and simulated priors")
      ->capture_default_str();
  app.add_option("--prior", prior,
                 "depth prior: simulated (from the LiDAR), npy (depth/ID.npy + confidence/ID.npy; nuscenes: "
                 "ID = the camera's sample_data token), none")
      ->capture_default_str();
  std::string scene = i2p::synth::scene_family_name(i2p::synth::kDefaultSceneFamily);
  app.add_option(
         "--scene", scene,
         "synthetic: scene family urban, highway, rural, suburban, corridor or mixed (a seeded draw of "
         "the first four; docs/data-and-protocol.md)")
      ->capture_default_str();
  double foliage_depth_m = 0;
  app.add_option("--lidar-foliage-m", foliage_depth_m,
                 "synthetic: mean depth (m) the scanner's returns reach behind foliage's surface (0: on it; "
                 "docs/data-and-protocol.md)")
      ->capture_default_str();
  std::string prior_model = "layered";
  app.add_option(
         "--prior-model", prior_model,
         "simulated prior's error model: layered, tilt-haze, lowres or dilated (docs/data-and-protocol.md)")
      ->capture_default_str();
  app.add_option("--prior-level", prior_level, "simulated prior level: default or poor")
      ->capture_default_str();
  app.add_option(
         "--confidence-kind", confidence_kind,
         "meaning of confidence/ID.npy: uncertainty (UniDepthV2's raw output) or confidence (in [0,1])")
      ->capture_default_str();
  app.add_option("--crop", crop, "centre (evaluation) or random (training-style) crop")
      ->capture_default_str();
  app.add_option("--image-scale", protocol.image_scale, "image resize factor")->capture_default_str();
  app.add_option("--crop-width", protocol.crop_width, "crop width after resizing (px)")
      ->capture_default_str();
  app.add_option("--crop-height", protocol.crop_height, "crop height after resizing (px)")
      ->capture_default_str();
  app.add_option("--voxel", protocol.voxel_m, "voxel size (m)")->capture_default_str();
  app.add_option("--points", protocol.num_points, "points per sample")->capture_default_str();
  app.add_option("--max-translation", protocol.max_translation_m, "t_x, t_z ~ U(-v, v) (m)")
      ->capture_default_str();
  app.add_option(
      "--max-yaw-deg",
      [&](const CLI::results_t& r) {
        protocol.max_yaw_rad = std::stod(r[0]) * M_PI / 180.0;
        return true;
      },
      "yaw ~ U(-v, v) (deg, default 180)");
  app.add_option("--json", json_path, "write the summary as JSON");
  app.add_option("--csv", csv_path, "write one row per sample as CSV");
  app.add_option("--threads", threads, "samples in parallel")->capture_default_str();
  app.add_option("--batch", batch, "inputs per engine call")->capture_default_str();
  app.add_flag("--no-progress", no_progress, "no progress bar");
  bool print_settings = false;
  app.add_flag("--print-settings", print_settings,
               "print the geometric engine's effective settings (the defaults with --set applied) as key = "
               "value lines and exit");
  CLI11_PARSE(app, argc, argv);
  // The protocol options default to the dataset's protocol (nuScenes: 0.2 scale, 320x160); given ones win.
  if (data == "nuscenes") {
    auto given = i2p::data::ProtocolSettings::nuscenes();
    if (app.count("--image-scale")) given.image_scale = protocol.image_scale;
    if (app.count("--crop-width")) given.crop_width = protocol.crop_width;
    if (app.count("--crop-height")) given.crop_height = protocol.crop_height;
    if (app.count("--voxel")) given.voxel_m = protocol.voxel_m;
    if (app.count("--points")) given.num_points = protocol.num_points;
    if (app.count("--max-translation")) given.max_translation_m = protocol.max_translation_m;
    if (app.count("--max-yaw-deg")) given.max_yaw_rad = protocol.max_yaw_rad;
    protocol = given;
  }
  if (print_settings) {
    auto gs = i2p::engines::parse_geometric_settings(engine_settings);
    if (!gs) return fail(gs.error());
    std::cout << i2p::engines::geometric_settings_text(*gs);
    return 0;
  }

  auto prior_source = i2p::eval::parse_prior_source(prior);
  if (!prior_source) return fail(prior_source.error());
  auto level = i2p::data::parse_prior_level(prior_level);
  if (!level) return fail(level.error());
  auto model = i2p::data::parse_prior_model(prior_model);
  if (!model) return fail(model.error());
  auto family = i2p::synth::parse_scene_family(scene);
  if (!family) return fail(family.error());
  if (app.count("--lidar-foliage-m") && data != "synthetic")
    return fail(i2p::invalid_argument("--lidar-foliage-m applies to --data synthetic only"));
  if (!(foliage_depth_m >= 0 && foliage_depth_m <= 5))
    return fail(i2p::invalid_argument("--lidar-foliage-m must be in [0, 5] m"));
  if (app.count("--scene") && data != "synthetic")
    return fail(i2p::invalid_argument("--scene applies to --data synthetic only"));
  if (crop != "centre" && crop != "random")
    return fail(i2p::invalid_argument("--crop must be centre or random"));
  const auto crop_mode = crop == "centre" ? i2p::data::CropMode::kCentre : i2p::data::CropMode::kRandom;

  auto kind = i2p::data::parse_confidence_kind(confidence_kind);
  if (!kind) return fail(kind.error());
  // The fields every dataset's source options share (the npy confidence kind: the file datasets').
  auto set_sampling = [&](auto& so) {
    so.perturbations = perturbations;
    so.seed = seed;
    so.protocol = protocol;
    so.prior = *prior_source;
    so.prior_level = *level;
    so.prior_model = *model;
    if constexpr (requires { so.npy_confidence_kind; }) so.npy_confidence_kind = *kind;
    so.crop = crop_mode;
  };
  i2p::Result<std::unique_ptr<i2p::eval::SampleSource>> source = i2p::invalid_argument("");
  if (data == "synthetic") {
    if (count < 1) return fail(i2p::invalid_argument("--count is required (>= 1) with --data synthetic"));
    i2p::eval::SyntheticSourceOptions so;
    so.count = count;
    so.frames = i2p::tools::split_csv(frames);
    set_sampling(so);
    so.scene_family = *family;
    so.foliage_depth_m = foliage_depth_m;
    source = i2p::eval::make_synthetic_source(so);
  } else if (data == "kitti") {
    if (root.empty()) return fail(i2p::invalid_argument("--root is required with --data kitti"));
    i2p::eval::KittiSourceOptions so;
    so.root = root;
    so.frames = i2p::tools::split_csv(frames);
    so.sequences = i2p::tools::split_csv(sequences);
    set_sampling(so);
    source = i2p::eval::make_kitti_source(so);
  } else if (data == "nuscenes") {
    if (root.empty()) return fail(i2p::invalid_argument("--root is required with --data nuscenes"));
    i2p::eval::NuscenesSourceOptions so;
    so.root = root;
    so.dataset = nuscenes;
    so.dataset.scenes = i2p::tools::split_csv(scenes);
    so.frames = i2p::tools::split_csv(frames);
    set_sampling(so);
    source = i2p::eval::make_nuscenes_source(so);
  } else {
    return fail(
        i2p::invalid_argument("--data '" + data + "' is unknown (expected kitti, nuscenes or synthetic)"));
  }
  if (!source) return fail(source.error());

  i2p::eval::GroundTruthTable ground_truth;
  i2p::engines::EngineOptions eo;
  eo.checkpoint = checkpoint;
  eo.ransac_pnp = ransac_pnp;
  eo.settings = engine_settings;
  eo.ground_truth = ground_truth.lookup();
  auto engine = i2p::engines::make_engine(engine_name, eo);
  if (!engine) return fail(engine.error());

  spdlog::set_pattern("%v");
  spdlog::info("i2p-eval: engine {} on {} ({} samples, prior {}, seed {}, {} thread(s))", (*engine)->name(),
               (*source)->data_name(), (*source)->size(), (*source)->prior_label(), seed, threads);
  i2p::eval::EvalOptions opts;
  opts.threads = threads;
  opts.batch = batch;
  opts.progress = !no_progress;
  opts.init_from_ground_truth = init_truth;
  auto report = i2p::eval::evaluate(**engine, **source, ground_truth, opts);
  if (!report) return fail(report.error());

  std::cout << i2p::eval::format_table(*report);
  // nuScenes: say how many samples merged fewer LiDAR sweeps than asked (the diagnostics carry each
  // sample's).
  int short_of_sweeps = 0;
  for (const auto& r : report->records) {
    double used = -1, asked = -1;
    for (const auto& [name, value] : r.result.diagnostics) {
      if (name == "sweeps") used = value;
      if (name == "sweeps_requested") asked = value;
    }
    if (used >= 0 && used < asked) ++short_of_sweeps;
  }
  if (short_of_sweeps > 0)  // on stderr: stdout's last line stays the table row
    std::fprintf(
        stderr,
        "i2p-eval: %d of %zu samples merged fewer sweeps than --sweeps (a scene's first key frames, or "
        "sweep files missing): the CSV's diagnostics say how many each\n",
        short_of_sweeps, report->records.size());
  if (!json_path.empty())
    if (auto st = i2p::eval::write_json(json_path, *report); !st) return fail(st.error());
  if (!csv_path.empty())
    if (auto st = i2p::eval::write_csv(csv_path, *report); !st) return fail(st.error());
  return 0;
}
