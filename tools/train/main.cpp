// i2p-train: trains the DPA-I2P network (core/model) on protocol samples -- synthetic scenes or KITTI
// odometry -- with Adam (paper IV-A), validating after every epoch (RTE / RRE / Acc of the coarse and the
// final pose) and writing a checkpoint per epoch, a CSV log of every step and a loss-curve picture.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>
#include <sstream>

#include "i2p/common/file.hpp"
#include "i2p/engines/dpa_engine.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/model/network.hpp"
#include "i2p/tools/cli.hpp"

namespace {

using namespace i2p;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

int fail(const std::string& what) {
  std::fprintf(stderr, "i2p-train: %s\n", what.c_str());
  return 2;
}

struct Batch {
  std::vector<data::Sample> samples;
  Status status;
};

Batch load_batch(const eval::SampleSource& src, const std::vector<size_t>& indices) {
  Batch b;
  for (size_t i : indices) {
    auto s = src.sample(i);
    if (!s) {
      b.status = s.error();
      return b;
    }
    b.samples.push_back(std::move(*s));
  }
  return b;
}

torch::Tensor ground_truth(const std::vector<data::Sample>& samples) {
  std::vector<geometry::Pose> p;
  for (const auto& s : samples) p.push_back(s.T_cam_cloud_gt);
  return model::poses_to_tensor(p);
}

// With external_coarse, `starts` draws each sample's T_init (model::perturb_start about the truth).
Result<model::NetworkInputs> inputs_of(const std::vector<data::Sample>& samples, const model::ModelConfig& c,
                                       std::uint64_t seed, std::mt19937_64* starts) {
  std::vector<model::SampleView> views;
  for (const auto& s : samples) views.push_back(engines::sample_view(s.input));
  auto in = model::make_inputs(views, c, seed);
  if (in && c.external_coarse && starts) {
    std::vector<geometry::Pose> init;
    for (const auto& s : samples) init.push_back(model::perturb_start(s.T_cam_cloud_gt, c, *starts));
    in->T_init = model::poses_to_tensor(init);
  }
  return in;
}

struct Validation {
  geometry::ErrorSummary coarse, final;
  // The last stage's correspondences: median reprojection error under the truth (px) and the spread of the 2D
  // keypoints (px, standard deviation over the queries): a collapse onto one point shows as a small spread.
  double reproj_px = 0, spread_px = 0;
};

// "coarse" is T_f: the coarse branch's pose, or with external_coarse the start drawn about the truth (the
// same starts every epoch: drawn from start_seed in sample order). config: the network's, with this run's
// training settings (its init_noise_* draw the starts).
Validation validate(model::DpaNet& net, const model::ModelConfig& config, const eval::SampleSource& src,
                    int batch, std::uint64_t start_seed) {
  net->eval();
  std::mt19937_64 starts(start_seed);
  c10::InferenceMode guard;
  std::vector<geometry::PoseError> ec, ef;
  std::vector<double> reproj, spread;
  for (size_t i = 0; i < src.size(); i += static_cast<size_t>(batch)) {
    std::vector<size_t> idx;
    for (size_t j = i; j < std::min(src.size(), i + static_cast<size_t>(batch)); ++j) idx.push_back(j);
    auto b = load_batch(src, idx);
    if (!b.status) continue;
    auto in = inputs_of(b.samples, config, 0, &starts);
    if (!in) continue;
    auto out = net->forward(*in);
    {
      const auto& last = out.stages.back();
      auto T_gt = ground_truth(b.samples);
      auto proj = model::project_points(last.kp3d, T_gt, in->K);
      auto r = (proj.uv - last.kp2d).norm(2, -1);  // [B, Q]
      auto ok = proj.z > config.gn_min_depth_m;
      for (int64_t k = 0; k < r.size(0); ++k) {
        auto rk = r[k].masked_select(ok[k]);
        if (rk.numel() > 0) reproj.push_back(rk.median().item<double>());
        spread.push_back(last.kp2d[k].std(0).norm().item<double>());
      }
    }
    for (size_t k = 0; k < b.samples.size(); ++k) {
      const auto& gt = b.samples[k].T_cam_cloud_gt;
      ec.push_back(geometry::pose_error(model::pose_from_tensor(out.T_coarse[static_cast<int64_t>(k)]), gt));
      ef.push_back(geometry::pose_error(model::pose_from_tensor(out.T_final()[static_cast<int64_t>(k)]), gt));
    }
  }
  net->train();
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  return {geometry::summarize(ec), geometry::summarize(ef), median(reproj), median(spread)};
}

// Loss curve (total, and the refined-stage term) per step, smoothed over `window` steps, as a PNG.
void plot_losses(const fs::path& path, const std::vector<double>& total, const std::vector<double>& refine,
                 const std::vector<std::pair<size_t, double>>& val_rte) {
  if (total.size() < 2) return;
  const int W = 900, H = 420, L = 70, R = 20, T = 30, B = 50;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  auto smooth = [](const std::vector<double>& v, size_t w) {
    std::vector<double> out(v.size());
    double acc = 0;
    for (size_t i = 0; i < v.size(); ++i) {
      acc += v[i];
      if (i >= w) acc -= v[i - w];
      out[i] = acc / static_cast<double>(std::min(i + 1, w));
    }
    return out;
  };
  const size_t win = std::max<size_t>(1, total.size() / 50);
  auto st = smooth(total, win), sr = smooth(refine, win);
  double ymax = 0;
  for (double v : st) ymax = std::max(ymax, v);
  for (auto& [s, v] : val_rte) ymax = std::max(ymax, v);
  ymax *= 1.05;
  auto px = [&](size_t i, double y) {
    return cv::Point(
        L + static_cast<int>((W - L - R) * static_cast<double>(i) / static_cast<double>(total.size() - 1)),
        H - B - static_cast<int>((H - T - B) * std::clamp(y / ymax, 0.0, 1.0)));
  };
  cv::rectangle(img, {L, T}, {W - R, H - B}, cv::Scalar(0, 0, 0), 1);
  for (size_t i = 1; i < st.size(); ++i) {
    cv::line(img, px(i - 1, st[i - 1]), px(i, st[i]), cv::Scalar(200, 80, 0), 2, cv::LINE_AA);
    cv::line(img, px(i - 1, sr[i - 1]), px(i, sr[i]), cv::Scalar(0, 140, 0), 1, cv::LINE_AA);
  }
  for (auto& [s, v] : val_rte)
    cv::circle(img, px(std::min(s, total.size() - 1), v), 4, cv::Scalar(0, 0, 220), cv::FILLED, cv::LINE_AA);
  auto text = [&](const std::string& t, cv::Point p, cv::Scalar c) {
    cv::putText(img, t, p, cv::FONT_HERSHEY_SIMPLEX, 0.45, c, 1, cv::LINE_AA);
  };
  text("training loss (blue: total, green: refined stages), red: validation mean RTE (m)", {L, 20},
       {0, 0, 0});
  text("0", {L - 15, H - B + 5}, {0, 0, 0});
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", ymax);
  text(buf, {5, T + 10}, {0, 0, 0});
  text("step " + std::to_string(total.size()), {W - R - 80, H - B + 20}, {0, 0, 0});
  cv::imwrite(path.string(), img);
}

// What i2p-train reads its samples from (the --data options).
struct DataArgs {
  std::string data = "synthetic", root, sequences = "00,01,02,03,04,05,06,07,08", val_sequences = "09,10";
  std::string prior = "simulated", version = "v1.0-mini", scenes, val_scenes, camera = "CAM_FRONT";
  int count = 64, val_count = 16, sweeps = data::kNuscenesDefaultSweeps;
  std::uint64_t seed = 1, val_seed = 1000;
};

// Training samples: random crops, a fresh perturbation of every frame in every epoch (perturbation e of frame
// f is sample f * epochs + e, so `perturbations` = epochs). Validation: centre crops, one perturbation,
// frames kept apart (another seed, sequences or scenes).
struct TrainData {
  std::unique_ptr<eval::SampleSource> train, val;
  std::string label;  // recorded in the checkpoints
};

Result<TrainData> synthetic_data(const DataArgs& a, int perturbations, eval::PriorSource prior) {
  if (prior != eval::PriorSource::kSimulated)
    return invalid_argument(
        "--data synthetic simulates its prior; for prior files write a layout (i2p-synth --layout "
        "nuscenes --out DIR) and train with --data nuscenes --root DIR --prior npy");
  eval::SyntheticSourceOptions o;
  o.count = a.count;
  o.seed = a.seed;
  o.perturbations = perturbations;
  o.crop = data::CropMode::kRandom;
  auto s = eval::make_synthetic_source(o);
  if (!s) return s.error();
  o.count = a.val_count;
  o.seed = a.val_seed;
  o.perturbations = 1;
  o.crop = data::CropMode::kCentre;
  auto v = eval::make_synthetic_source(o);
  if (!v) return v.error();
  return TrainData{std::move(*s), std::move(*v),
                   "synthetic --seed " + std::to_string(a.seed) + " --count " + std::to_string(a.count) +
                       " (simulated prior)"};
}

Result<TrainData> kitti_odometry_data(const DataArgs& a, int perturbations, eval::PriorSource prior) {
  if (a.root.empty()) return invalid_argument("--data kitti-odometry needs --root DIR (holding sequences/)");
  eval::KittiSourceOptions o;
  o.root = a.root;
  o.sequences = i2p::tools::split_csv(a.sequences);
  o.seed = a.seed;
  o.prior = prior;
  o.perturbations = perturbations;
  o.crop = data::CropMode::kRandom;
  auto s = eval::make_kitti_source(o);
  if (!s) return s.error();
  o.sequences = i2p::tools::split_csv(a.val_sequences);
  o.perturbations = 1;
  o.crop = data::CropMode::kCentre;
  auto v = eval::make_kitti_source(o);
  if (!v) return v.error();
  std::string label =
      "kitti-odometry " + a.root + " sequences " + a.sequences + " (" + (*s)->prior_label() + " prior)";
  return TrainData{std::move(*s), std::move(*v), std::move(label)};
}

Result<TrainData> nuscenes_data(const DataArgs& a, int perturbations, eval::PriorSource prior) {
  if (a.root.empty()) return invalid_argument("--data nuscenes needs --root DIR (the devkit root)");
  if (a.val_scenes.empty())
    return invalid_argument("--data nuscenes needs --val-scenes (scenes kept apart for validation)");
  eval::NuscenesSourceOptions o;
  o.root = a.root;
  o.dataset.version = a.version;
  o.dataset.camera = a.camera;
  o.dataset.sweeps = a.sweeps;
  o.seed = a.seed;
  o.prior = prior;
  const auto val = i2p::tools::split_csv(a.val_scenes);
  auto all = data::NuscenesDataset::open(a.root, o.dataset);
  if (!all) return all.error();
  std::vector<std::string> train_scenes = i2p::tools::split_csv(a.scenes);
  if (train_scenes.empty())  // every scene not kept for validation
    for (const auto& ref : all->samples())
      if (std::find(val.begin(), val.end(), ref.scene_name) == val.end() &&
          std::find(train_scenes.begin(), train_scenes.end(), ref.scene_name) == train_scenes.end())
        train_scenes.push_back(ref.scene_name);
  for (const auto& v : val)
    if (std::find(train_scenes.begin(), train_scenes.end(), v) != train_scenes.end())
      return invalid_argument("--scenes and --val-scenes share " + v + ": keep validation apart");
  if (train_scenes.empty())
    return invalid_argument("--data nuscenes: no training scene is left besides --val-scenes");
  o.dataset.scenes = train_scenes;
  o.perturbations = perturbations;
  o.crop = data::CropMode::kRandom;
  auto s = eval::make_nuscenes_source(o);
  if (!s) return s.error();
  o.dataset.scenes = val;
  o.perturbations = 1;
  o.crop = data::CropMode::kCentre;
  auto v = eval::make_nuscenes_source(o);
  if (!v) return v.error();
  std::string label = "nuscenes " + a.root + " " + a.version + ", " + std::to_string(train_scenes.size()) +
                      " training scene(s) (" + (*s)->prior_label() + " prior, " + std::to_string(a.sweeps) +
                      " sweeps)";
  return TrainData{std::move(*s), std::move(*v), std::move(label)};
}

Result<TrainData> make_sources(const DataArgs& a, int perturbations, eval::PriorSource prior) {
  if (a.data == "synthetic") return synthetic_data(a, perturbations, prior);
  if (a.data == "kitti-odometry") return kitti_odometry_data(a, perturbations, prior);
  if (a.data == "nuscenes") return nuscenes_data(a, perturbations, prior);
  return invalid_argument("--data: '" + a.data + "' is not one of synthetic, kitti-odometry, nuscenes");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Train the DPA-I2P network (core/model) on protocol samples"};
  DataArgs d;
  std::string &data = d.data, &root = d.root, &sequences = d.sequences, &val_sequences = d.val_sequences;
  std::string &prior = d.prior, &version = d.version, &scenes = d.scenes, &val_scenes = d.val_scenes,
              &camera = d.camera;
  int &count = d.count, &val_count = d.val_count, &sweeps = d.sweeps;
  std::uint64_t &seed = d.seed, &val_seed = d.val_seed;
  std::string preset = "small", config_path, out_dir = "runs/dpa", resume;
  int epochs = -1, batch = -1, threads = 2, coarse_epochs = -1, max_minutes = 0;
  double lr = -1;
  bool no_progress = false, external_coarse = false;
  double reproj = -1;
  app.add_option("--data", data, "synthetic, kitti-odometry or nuscenes")->capture_default_str();
  app.add_option("--prior", prior,
                 "depth prior: simulated (synthetic: from the rendered depth; kitti-odometry, nuscenes: from "
                 "the LiDAR) or npy "
                 "(the dataset's depth/ and confidence/ files, UniDepthV2's uncertainty)")
      ->check(CLI::IsMember({"simulated", "npy"}))
      ->capture_default_str();
  app.add_option("--version", version, "nuscenes: the tables' folder")->capture_default_str();
  app.add_option("--scenes", scenes,
                 "nuscenes: training scenes, comma-separated (default: every scene not in --val-scenes)");
  app.add_option("--val-scenes", val_scenes, "nuscenes: validation scenes, comma-separated (required)");
  app.add_option("--camera", camera, "nuscenes: camera channel")->capture_default_str();
  app.add_option("--sweeps", sweeps, "nuscenes: LiDAR sweeps merged per sample")->capture_default_str();
  app.add_option("--count", count, "synthetic: training scenes")->capture_default_str();
  app.add_option("--seed", seed, "synthetic: scene seed of the training set (and of every random choice)")
      ->capture_default_str();
  app.add_option("--val-count", val_count, "synthetic: validation scenes")->capture_default_str();
  app.add_option("--val-seed", val_seed,
                 "synthetic: scene seed of the validation set (keep it apart from --seed)")
      ->capture_default_str();
  app.add_option("--root", root, "kitti-odometry: folder holding sequences/; nuscenes: the devkit root");
  app.add_option("--sequences", sequences, "kitti-odometry: training sequences")->capture_default_str();
  app.add_option("--val-sequences", val_sequences, "kitti-odometry: validation sequences")
      ->capture_default_str();
  app.add_option("--preset", preset, "model preset: small (2 CPU cores) or paper")->capture_default_str();
  app.add_option("--config", config_path,
                 "model config file (key = value lines over the preset; see ModelConfig::to_text)");
  app.add_option("--epochs", epochs, "epochs (default: the config's)");
  app.add_option("--coarse-epochs", coarse_epochs,
                 "first epochs training the coarse branch alone (default: the config's)");
  app.add_option("--batch", batch, "samples per step (default: the config's; paper 4)");
  app.add_option("--lr", lr, "Adam learning rate (default: the config's; paper 2e-4)");
  app.add_flag(
      "--external-coarse", external_coarse,
      "train the refinement only: T_f is the truth moved by the config's init_noise_* (at inference the "
      "geometric engine's pose); no coarse-only epochs");
  app.add_option("--reproj", reproj,
                 "weight of the correspondences' reprojection loss (lambda_reproj; default: the config's)");
  app.add_option("--threads", threads, "LibTorch intra-op threads")->capture_default_str();
  app.add_option("--out", out_dir, "folder for checkpoints, log.csv and loss.png")->capture_default_str();
  app.add_option("--resume", resume,
                 "continue from a checkpoint (its optimizer state is read from FILE.optim when present)");
  app.add_option("--max-minutes", max_minutes,
                 "stop (after a checkpoint) once this much time has passed; 0 = no limit");
  app.add_flag("--no-progress", no_progress, "no progress line");
  CLI11_PARSE(app, argc, argv);

  auto cfg = model::ModelConfig::preset(preset);
  if (!cfg) return fail(cfg.error().message);
  model::ModelConfig c = *cfg;
  std::string config_text;
  if (!config_path.empty()) {
    auto text = read_file(config_path, "--config");
    if (!text) return fail(text.error().message);
    config_text = std::move(*text);
    auto parsed = model::ModelConfig::parse(config_text, c);
    if (!parsed) return fail("--config " + config_path + ": " + parsed.error().message);
    c = *parsed;
  }
  if (epochs >= 0) c.epochs = epochs;
  if (batch > 0) c.batch = batch;
  if (lr > 0) c.lr = lr;
  if (coarse_epochs >= 0) c.coarse_only_epochs = coarse_epochs;
  if (external_coarse) {
    c.external_coarse = true;
    if (coarse_epochs < 0) c.coarse_only_epochs = 0;
  }
  if (reproj >= 0) c.lambda_reproj = reproj;
  // The network's input is the dataset's protocol crop (nuScenes: 320x160).
  const auto protocol =
      data == "nuscenes" ? data::ProtocolSettings::nuscenes() : data::ProtocolSettings::kitti();
  c.image_width = protocol.crop_width;
  c.image_height = protocol.crop_height;
  if (auto st = c.validate(); !st) return fail(st.error().message);
  auto prior_source = eval::parse_prior_source(prior);
  if (!prior_source) return fail(prior_source.error().message);
  torch::set_num_threads(threads);
  torch::manual_seed(seed);

  const int P = std::max(1, c.epochs);  // perturbations per training frame: one per epoch
  auto sources = make_sources(d, P, *prior_source);
  if (!sources) return fail(sources.error().message);
  std::unique_ptr<eval::SampleSource> train_src = std::move(sources->train),
                                      val_src = std::move(sources->val);
  const std::string data_label = sources->label;
  const size_t frames = train_src->size() / static_cast<size_t>(P);

  model::DpaNet net(c);
  int start_epoch = 0;
  auto adam = torch::optim::AdamOptions(c.lr).weight_decay(c.weight_decay);
  std::unique_ptr<torch::optim::Adam> opt;
  if (!resume.empty()) {
    model::CheckpointInfo info;
    auto loaded = model::load_checkpoint(resume, torch::kCPU, &info);
    if (!loaded) return fail("--resume: " + loaded.error().message);
    net = *loaded;
    // The checkpoint fixes the network; --config, --reproj and --epochs may change what only training reads
    // (e.g. a fine-tune from smaller start noise). Anything else that differs is refused, naming the key.
    const model::ModelConfig trained = net->config();
    if (external_coarse && !trained.external_coarse)
      return fail("--resume: --external-coarse, but the checkpoint was not trained so");
    model::ModelConfig want = trained;
    if (!config_text.empty()) {
      auto parsed = model::ModelConfig::parse(config_text, trained);
      if (!parsed) return fail("--config " + config_path + ": " + parsed.error().message);
      want = *parsed;
    }
    if (reproj >= 0) want.lambda_reproj = reproj;
    if (epochs >= 0) want.epochs = epochs;
    if (batch > 0) want.batch = batch;
    static const std::set<std::string> kTrainingOnly = {"init_noise_ground_m",
                                                        "init_noise_height_m",
                                                        "init_noise_yaw_deg",
                                                        "init_noise_tilt_deg",
                                                        "lambda_R",
                                                        "lambda_c",
                                                        "lambda_p",
                                                        "lambda_s",
                                                        "lambda_frustum",
                                                        "lambda_reproj",
                                                        "reproj_scale_px",
                                                        "stage_weights",
                                                        "epochs",
                                                        "coarse_only_epochs",
                                                        "batch"};
    std::istringstream a(trained.to_text()), b(want.to_text());
    for (std::string la, lb; std::getline(a, la) && std::getline(b, lb);) {
      const std::string key = la.substr(0, la.find(" = "));
      if (la != lb && !kTrainingOnly.count(key))
        return fail("--resume: --config changes '" + key +
                    "', which the checkpoint's network fixes (only the loss weights, "
                    "init_noise_*, batch and epochs may change on resume)");
    }
    c = want;
    start_epoch = static_cast<int>(info.epoch);
  }
  opt = std::make_unique<torch::optim::Adam>(net->parameters(), adam);
  if (!resume.empty() && fs::exists(resume + ".optim")) torch::load(*opt, resume + ".optim");
  net->train();

  fs::create_directories(out_dir);
  // A resumed run appends to the logs it finds in --out; a new file (a fresh run, or a resume into another
  // folder) starts with its header.
  auto open_log = [&](const char* name, const char* header) {
    const fs::path path = fs::path(out_dir) / name;
    const bool append = !resume.empty() && fs::exists(path) && fs::file_size(path) > 0;
    std::ofstream f(path, append ? std::ios::app : std::ios::trunc);
    if (!append) f << header << '\n';
    return f;
  };
  std::ofstream log =
      open_log("log.csv", "epoch,step,phase,loss,coarse,refine,support,frustum,reproj,seconds");
  std::ofstream val_log = open_log("validation.csv",
                                   "epoch,step,coarse_rte_m,coarse_rre_deg,coarse_acc,rte_m,rre_deg,acc,rte_"
                                   "std,rre_std,reproj_px,spread_px");
  {
    std::ofstream cfg_out(fs::path(out_dir) / "config.txt");
    cfg_out << c.to_text();
  }
  spdlog::info(
      "i2p-train: {} parameters ({:.2f} MB float32), data {} ({} frames x {} perturbations), validation {} "
      "samples",
      net->parameter_count(), static_cast<double>(net->parameter_count()) * 4.0 / 1e6, data_label, frames, P,
      val_src->size());

  std::vector<double> totals, refines;
  std::vector<std::pair<size_t, double>> val_points;
  const auto t_start = Clock::now();
  std::mt19937_64 rng(seed), starts(seed * 104729 + static_cast<std::uint64_t>(start_epoch));
  size_t step = 0;
  bool out_of_time = false;
  for (int epoch = start_epoch; epoch < c.epochs && !out_of_time; ++epoch) {
    const bool coarse_only = epoch < c.coarse_only_epochs;
    std::vector<size_t> order(frames);
    std::iota(order.begin(), order.end(), size_t{0});
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<std::vector<size_t>> batches;
    for (size_t i = 0; i + static_cast<size_t>(c.batch) <= frames; i += static_cast<size_t>(c.batch)) {
      std::vector<size_t> idx;
      for (size_t j = i; j < i + static_cast<size_t>(c.batch); ++j)
        idx.push_back(order[j] * static_cast<size_t>(P) + static_cast<size_t>(epoch % P));
      batches.push_back(idx);
    }
    if (batches.empty()) return fail("fewer frames than --batch");
    // The next batch is loaded (scene generation, protocol sampling) while this one trains.
    auto next = std::async(std::launch::async, load_batch, std::cref(*train_src), batches[0]);
    for (size_t bi = 0; bi < batches.size(); ++bi) {
      Batch b = next.get();
      if (bi + 1 < batches.size())
        next = std::async(std::launch::async, load_batch, std::cref(*train_src), batches[bi + 1]);
      if (!b.status) return fail(b.status.error().message);
      auto in = inputs_of(b.samples, c, seed * 7919 + step, &starts);
      if (!in) return fail(in.error().message);
      auto out = net->forward(*in, coarse_only);
      auto loss = model::compute_loss(out, *in, ground_truth(b.samples), c);
      opt->zero_grad();
      loss.total.backward();
      torch::nn::utils::clip_grad_norm_(net->parameters(), 10.0);
      opt->step();
      const double secs = std::chrono::duration<double>(Clock::now() - t_start).count();
      totals.push_back(loss.total.item<double>());
      refines.push_back(loss.refine);
      log << epoch + 1 << ',' << step << ',' << (coarse_only ? "coarse" : "full") << ',' << totals.back()
          << ',' << loss.coarse << ',' << loss.refine << ',' << loss.support << ',' << loss.frustum << ','
          << loss.reproj << ',' << secs << '\n';
      ++step;
      if (!no_progress) {
        std::fprintf(stderr,
                     "\repoch %d/%d  batch %zu/%zu  loss %.3f (coarse %.3f refine %.3f sup %.3f frustum %.3f "
                     "reproj %.3f)  %.0f s   ",
                     epoch + 1, c.epochs, bi + 1, batches.size(), totals.back(), loss.coarse, loss.refine,
                     loss.support, loss.frustum, loss.reproj, secs);
      }
      if (max_minutes > 0 && secs > 60.0 * max_minutes) {
        out_of_time = true;
        if (bi + 1 < batches.size()) next.wait();
        break;
      }
    }
    if (!no_progress) std::fprintf(stderr, "\n");
    log.flush();
    auto v = validate(net, c, *val_src, c.batch, val_seed);
    val_points.emplace_back(step, v.final.rte_m.mean);
    spdlog::info(
        "epoch {} validation ({} samples): {} RTE {:.2f} m RRE {:.2f} deg Acc {:.1f} % | final RTE {:.2f} +- "
        "{:.2f} m "
        "RRE {:.2f} +- {:.2f} deg Acc {:.1f} % | correspondences {:.1f} px off, spread {:.0f} px",
        epoch + 1, v.final.n, c.external_coarse ? "start" : "coarse", v.coarse.rte_m.mean,
        v.coarse.rre_deg.mean, v.coarse.acc_percent, v.final.rte_m.mean, v.final.rte_m.std,
        v.final.rre_deg.mean, v.final.rre_deg.std, v.final.acc_percent, v.reproj_px, v.spread_px);
    val_log << epoch + 1 << ',' << step << ',' << v.coarse.rte_m.mean << ',' << v.coarse.rre_deg.mean << ','
            << v.coarse.acc_percent << ',' << v.final.rte_m.mean << ',' << v.final.rre_deg.mean << ','
            << v.final.acc_percent << ',' << v.final.rte_m.std << ',' << v.final.rre_deg.std << ','
            << v.reproj_px << ',' << v.spread_px << '\n';
    val_log.flush();
    char name[32];
    std::snprintf(name, sizeof name, "epoch_%03d.pt", epoch + 1);
    const auto ckpt = (fs::path(out_dir) / name).string();
    if (auto st = model::save_checkpoint(net, ckpt, {epoch + 1, data_label}); !st)
      return fail(st.error().message);
    torch::save(*opt, ckpt + ".optim");
    fs::copy_file(ckpt, fs::path(out_dir) / "last.pt", fs::copy_options::overwrite_existing);
    fs::copy_file(ckpt + ".optim", fs::path(out_dir) / "last.pt.optim", fs::copy_options::overwrite_existing);
    plot_losses(fs::path(out_dir) / "loss.png", totals, refines, val_points);
    spdlog::info("checkpoint {}", ckpt);
  }
  return 0;
}
