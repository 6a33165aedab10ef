// i2p-synth: synthetic KITTI-like datasets (object layout plus depth priors), preview figures, and scan
// statistics compared with real KITTI scans.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "i2p/data/kitti.hpp"
#include "i2p/data/random.hpp"
#include "i2p/synth/dataset_writer.hpp"
#include "i2p/synth/nuscenes_writer.hpp"

namespace fs = std::filesystem;
using namespace i2p;

namespace {

int fail(const Error& e) {
  std::fprintf(stderr, "i2p-synth: %s: %s\n", to_string(e.code), e.message.c_str());
  return e.code == ErrorCode::kInvalidArgument ? 2 : 1;
}

std::string frame_id(int i) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%06d", i);
  return buf;
}

void print_stats_row(const std::string& name, const synth::ScanStats& s) {
  std::printf("| %s | %ld | %.1f | %.0f / %.0f / %.0f / %.0f / %.0f | %.1f | %.1f | %.2f |\n", name.c_str(),
              s.points, s.median_range_m, 100 * s.range_share[0], 100 * s.range_share[1],
              100 * s.range_share[2], 100 * s.range_share[3], 100 * s.range_share[4], 100 * s.frustum_share,
              100 * s.ground_share, s.mean_intensity);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Synthetic driving scenes in the KITTI object layout, with simulated UniDepth-like priors"};
  std::string out, prior = "default", figures, stats_root;
  int count = 10, threads = 1, first = 0;
  double figure_scale = 1.0;
  std::uint64_t seed = 0;
  std::string layout = "kitti";
  i2p::synth::NuscenesSynthSettings nus;
  app.add_option(
      "--out", out,
      "dataset root to write (kitti: ROOT/training/...; nuscenes: ROOT/<version>/*.json, samples/, sweeps/)");
  app.add_option("--layout", layout,
                 "kitti (the object layout, one frame per scene) or nuscenes (the devkit layout, --count "
                 "key-frame samples)")
      ->capture_default_str();
  app.add_option("--version", nus.version, "nuscenes: the tables' folder name")->capture_default_str();
  app.add_option("--samples-per-scene", nus.samples_per_scene, "nuscenes: key frames per scene (0.5 s apart)")
      ->capture_default_str();
  app.add_option("--count", count, "number of scenes")->capture_default_str();
  app.add_option("--first", first, "index of the first scene (scene i uses seed derive(S, i))")
      ->capture_default_str();
  app.add_option("--seed", seed, "dataset seed")->capture_default_str();
  app.add_option("--prior", prior, "simulated prior level: default or poor")->capture_default_str();
  std::string scene = synth::scene_family_name(synth::kDefaultSceneFamily);
  app.add_option(
         "--scene", scene,
         "scene family: urban, highway, rural, suburban, corridor or mixed (a seeded draw of the first "
         "four)")
      ->capture_default_str();
  std::string prior_model = "layered";
  app.add_option("--prior-model", prior_model,
                 "simulated prior's error model: layered, tilt-haze, lowres or dilated")
      ->capture_default_str();
  app.add_option("--threads", threads, "scenes generated in parallel")->capture_default_str();
  app.add_option("--figures", figures,
                 "write preview pictures (image, LiDAR overlay) of the scenes to this folder");
  app.add_option("--figure-scale", figure_scale, "resize factor of the pictures")->capture_default_str();
  app.add_option("--stats", stats_root,
                 "print scan statistics of the KITTI-layout dataset at this root (e.g. real KITTI)");
  CLI11_PARSE(app, argc, argv);

  auto level = data::parse_prior_level(prior);
  if (!level) return fail(level.error());
  auto model = data::parse_prior_model(prior_model);
  if (!model) return fail(model.error());
  auto family = synth::parse_scene_family(scene);
  if (!family) return fail(family.error());
  if (layout != "kitti" && layout != "nuscenes")
    return fail(invalid_argument("--layout must be kitti or nuscenes"));
  if (layout == "nuscenes") {
    if (out.empty() || !figures.empty() || !stats_root.empty())
      return fail(
          invalid_argument("--layout nuscenes writes a dataset: give --out (and no --figures or --stats)"));
    nus.prior_level = *level;
    nus.prior_model = *model;
    nus.scene_family = *family;
    const auto t0 = std::chrono::steady_clock::now();
    auto st = synth::write_nuscenes_dataset(
        out, count, seed, nus, threads, [&](int k, const synth::SceneInfo& info) {
          std::fprintf(stderr, "i2p-synth: %s (%s: %s%s%s)\n", synth::nuscenes_scene_name(k).c_str(),
                       info.family.c_str(), info.style.c_str(), info.repetitive ? ", repetitive" : "",
                       info.junction ? ", junction" : "");
        });
    if (!st) return fail(st.error());
    std::fprintf(stderr, "i2p-synth: %d sample(s) in the nuScenes layout (%s) in %.1f s, written to %s\n",
                 count, nus.version.c_str(),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), out.c_str());
    return 0;
  }
  if (count < 0 || threads < 1) return fail(invalid_argument("--count must be >= 0 and --threads >= 1"));
  auto save_figure = [&](const std::string& name, const data::ImageRgb8& img) {
    fs::create_directories(figures);
    const auto w = static_cast<int>(std::lround(img.width * figure_scale)),
               h = static_cast<int>(std::lround(img.height * figure_scale));
    return data::write_png(fs::path(figures) / name,
                           figure_scale == 1.0 ? img : data::resize_image(img, w, h));
  };
  if (out.empty() && figures.empty() && stats_root.empty())
    return fail(invalid_argument("nothing to do: give --out, --figures or --stats"));

  std::printf(
      "| scans | points | median range (m) | range share %% 0-10 / 10-20 / 20-40 / 40-80 / 80+ m | in camera "
      "frustum %% | ground %% | mean intensity |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  if (!stats_root.empty()) {
    auto ds = data::KittiDataset::open(stats_root);
    if (!ds) return fail(ds.error());
    for (const auto& ref : ds->frames()) {
      auto f = data::KittiDataset::load(ref);
      if (!f) return fail(f.error());
      print_stats_row(stats_root + " " + ref.id, synth::scan_stats(f->cloud_velo, f->T_cam_velo, f->camera));
      if (!figures.empty()) {
        std::string name = "real_" + ref.id;
        std::replace(name.begin(), name.end(), '/', '_');
        (void)save_figure(name + ".png", f->image);
        (void)save_figure(name + "_lidar.png",
                          synth::lidar_overlay(f->image, f->cloud_velo, f->T_cam_velo, f->camera));
      }
    }
  }
  if (out.empty() && figures.empty()) return 0;

  synth::SynthSettings settings;
  settings.prior_level = *level;
  settings.prior_model = *model;
  settings.scene_family = *family;
  std::atomic<int> next{0}, done{0};
  std::atomic<bool> failed{false};
  std::mutex print_mutex;
  const auto t0 = std::chrono::steady_clock::now();
  auto worker = [&] {
    for (int k = next++; k < count && !failed; k = next++) {
      const int index = first + k;
      const auto f =
          synth::make_synthetic_frame(data::derive_seed(seed, {static_cast<std::uint64_t>(index)}), settings);
      const std::string id = frame_id(index);
      if (!out.empty())
        if (auto st = synth::write_kitti_frame(f, out, id); !st) {
          std::lock_guard<std::mutex> lock(print_mutex);
          fail(st.error());
          failed = true;
          return;
        }
      if (!figures.empty()) {
        (void)save_figure("synthetic_" + id + ".png", f.image);
        (void)save_figure("synthetic_" + id + "_lidar.png",
                          synth::lidar_overlay(f.image, f.cloud_velo, f.T_cam_velo, f.camera));
      }
      std::lock_guard<std::mutex> lock(print_mutex);
      print_stats_row("synthetic " + id + " (" + f.info.family + ": " + f.info.style +
                          (f.info.repetitive ? ", repetitive" : "") +
                          (f.info.low_texture ? ", low texture" : "") +
                          (f.info.junction ? ", junction" : "") + ")",
                      synth::scan_stats(f.cloud_velo, f.T_cam_velo, f.camera));
      ++done;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (failed) return 1;
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::fprintf(stderr, "i2p-synth: %d scene(s) in %.1f s (%.2f s per scene per thread)%s%s\n", done.load(),
               secs, done ? secs * threads / done : 0.0, out.empty() ? "" : ", written to ", out.c_str());
  return 0;
}
