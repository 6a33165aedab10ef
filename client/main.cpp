// i2p-client: health checks, single registrations (with overlay pictures) and load tests against i2p-server.
#include <google/protobuf/text_format.h>
#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>

#include "grpc/health/v1/health.grpc.pb.h"
#include "i2p/api/allocator.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/client/client.hpp"
#include "i2p/client/request_files.hpp"
#include "i2p/data/kitti.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/geometry/metrics.hpp"

namespace {

using namespace i2p;
namespace v1 = ::i2p::v1;

int fail(const std::string& message, int code = 1) {
  std::cerr << "i2p-client: " << message << "\n";
  return code;
}

struct Common {
  std::vector<std::string> servers = {"localhost:50051"};
  int timeout_ms = 10000;
  double max_message_mb = 64;
  client::SecurityFiles security_files;
  client::Security security;  // loaded from security_files before a subcommand runs
  size_t max_bytes() const {
    return static_cast<size_t>(std::clamp(max_message_mb, 1.0, 2047.0) * 1024 * 1024);
  }
  std::shared_ptr<grpc::Channel> channel(const std::string& server) const {
    return client::make_channel(server, max_bytes(), 0, security);
  }
  // A call's context: the deadline and the token.
  void prepare(grpc::ClientContext& ctx) const {
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(timeout_ms));
    client::authorize(ctx, security);
  }
};

// Where a sample comes from: KITTI frames, a nuScenes sample, a synthetic scene, or files.
struct SampleArgs {
  std::string kitti_root, frame;
  std::string nuscenes_root, nuscenes_version = "v1.0-mini", nuscenes_sample;
  std::string prior = "simulated";
  std::uint64_t perturb_seed = 0;
  long synthetic = -1;  // index of a synthetic scene
  std::uint64_t seed = 0;
  std::string prior_level = "default";
};

Result<std::unique_ptr<eval::SampleSource>> open_source(const SampleArgs& a, int count) {
  auto level = data::parse_prior_level(a.prior_level);
  if (!level) return level.error();
  auto prior = eval::parse_prior_source(a.prior);
  if (!prior) return prior.error();
  if (!a.nuscenes_root.empty()) {
    // The devkit sample in the paper's nuScenes protocol (the server must run --protocol nuscenes).
    eval::NuscenesSourceOptions n;
    n.root = a.nuscenes_root;
    n.dataset.version = a.nuscenes_version;
    if (!a.nuscenes_sample.empty()) n.frames = {a.nuscenes_sample};
    n.seed = a.perturb_seed;
    n.prior = *prior;
    n.prior_level = *level;
    return eval::make_nuscenes_source(n);
  }
  if (!a.kitti_root.empty()) {
    eval::KittiSourceOptions k;
    k.root = a.kitti_root;
    if (!a.frame.empty()) k.frames = {a.frame};
    k.seed = a.perturb_seed;
    k.prior = *prior;
    k.prior_level = *level;
    return eval::make_kitti_source(k);
  }
  if (*prior == eval::PriorSource::kNpy)
    return invalid_argument("--prior npy needs --kitti-root or --nuscenes-root");
  eval::SyntheticSourceOptions s;
  s.count = count;
  s.seed = a.seed;
  s.prior_level = *level;
  return eval::make_synthetic_source(s);
}

std::string fmt_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

double ms_of(std::int64_t us) { return static_cast<double>(us) / 1e3; }

// One protocol sample: the KITTI frame (--kitti-root, --frame) or synthetic scene --synthetic of --seed.
Result<data::Sample> load_sample(const SampleArgs& a) {
  const long index = a.kitti_root.empty() && a.nuscenes_root.empty() ? std::max(0L, a.synthetic) : 0;
  auto src = open_source(a, static_cast<int>(index + 1));
  if (!src) return src.error();
  return (*src)->sample(static_cast<size_t>(index));
}

void print_pose(const geometry::Pose& T) {
  const auto& q = T.quaternion();
  const auto& t = T.translation_m();
  std::printf("T_cam_cloud  q (w x y z) = %.6f %.6f %.6f %.6f   t = %.3f %.3f %.3f m\n", q.w(), q.x(), q.y(),
              q.z(), t.x(), t.y(), t.z());
  const Eigen::Matrix4d M = T.matrix();
  for (int r = 0; r < 4; ++r)
    std::printf("  [% .6f % .6f % .6f % .4f]\n", M(r, 0), M(r, 1), M(r, 2), M(r, 3));
}

int cmd_health(const Common& c) {
  int worst = 0;
  for (const auto& server : c.servers) {
    auto stub = grpc::health::v1::Health::NewStub(c.channel(server));
    grpc::ClientContext ctx;
    c.prepare(ctx);
    grpc::health::v1::HealthCheckRequest req;
    grpc::health::v1::HealthCheckResponse resp;
    const auto st = stub->Check(&ctx, req, &resp);
    if (!st.ok()) {
      std::printf("%s: unreachable (%s)\n", server.c_str(), st.error_message().c_str());
      worst = std::max(worst, 2);
      continue;
    }
    const bool serving = resp.status() == grpc::health::v1::HealthCheckResponse::SERVING;
    std::printf("%s: %s\n", server.c_str(),
                grpc::health::v1::HealthCheckResponse::ServingStatus_Name(resp.status()).c_str());
    if (!serving) worst = std::max(worst, 1);
  }
  return worst;  // 0 = all serving, 1 = some not serving, 2 = some unreachable
}

int cmd_info(const Common& c) {
  auto stub = v1::Registration::NewStub(c.channel(c.servers.front()));
  grpc::ClientContext ctx;
  c.prepare(ctx);
  v1::ServerInfo info;
  const auto st = stub->GetServerInfo(&ctx, {}, &info);
  if (!st.ok()) return fail("GetServerInfo: " + st.error_message());
  std::string text;
  google::protobuf::TextFormat::PrintToString(info, &text);
  std::cout << text;
  return 0;
}

struct RegisterArgs {
  SampleArgs sample;
  client::FileRequestArgs files;  // used when files.image is given
  std::string depth_key, engine, overlay, image_format = "raw";
  bool json = false;
};

int cmd_register(const Common& c, const RegisterArgs& a) {
  v1::RegisterRequest req;
  std::optional<geometry::Pose> gt;
  data::ImageRgb8 image;
  geometry::PinholeCamera camera;
  data::PointCloud cloud;
  geometry::Pose T_sent_file;  // composed onto the server's pose so that it refers to the --cloud file
  const auto encoding = a.image_format == "png" ? api::ImageEncoding::kPng : api::ImageEncoding::kRaw;
  const auto& f = a.files;
  if (f.image.empty() && (!f.scanner_origin.empty() || f.scanner_top_deg))
    return fail(std::string(f.scanner_origin.empty() ? "--scanner-top-deg" : "--scanner-origin") +
                " applies to --image / --cloud files (protocol samples carry their rig's)");
  if (!f.image.empty()) {
    auto files = f;
    files.encoding = encoding;
    auto built = client::request_from_files(files);
    if (!built) return fail(built.error().message);
    req = std::move(built->request);
    image = std::move(built->image);
    camera = built->camera;
    cloud = std::move(built->cloud);
    T_sent_file = built->T_sent_file;
  } else {
    // A protocol sample: a KITTI frame, a nuScenes sample or a synthetic scene, perturbed; the ground truth
    // is known.
    auto s = load_sample(a.sample);
    if (!s) return fail(s.error().message);
    req = api::make_request(s->input, encoding, a.depth_key.empty());
    image = s->input.image;
    camera = s->input.camera;
    cloud = s->input.cloud;
    gt = s->T_cam_cloud_gt;
    req.set_request_id(s->input.id.empty() ? s->frame_id : s->input.id);
  }
  if (!a.depth_key.empty()) req.set_depth_key(a.depth_key);
  if (!a.engine.empty()) req.set_engine(a.engine);
  if (req.request_id().empty() || req.request_id() == "cli")
    req.set_request_id("cli-" + std::to_string(getpid()));

  auto stub = v1::Registration::NewStub(c.channel(c.servers.front()));
  grpc::ClientContext ctx;
  c.prepare(ctx);
  v1::RegisterResponse resp;
  const auto t0 = std::chrono::steady_clock::now();
  const auto st = stub->Register(&ctx, req, &resp);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!st.ok()) {
    std::cerr << "i2p-client: Register failed: " << api::status_code_name(static_cast<int>(st.error_code()))
              << ": " << st.error_message() << "\n";
    return 3;
  }
  auto T = api::from_proto(resp.t_cam_cloud(), "T_cam_cloud");
  if (!T) return fail(T.error().message);
  if (!f.image.empty()) {
    T = *T * T_sent_file;
    api::to_proto(*T, resp.mutable_t_cam_cloud());
  }
  std::optional<geometry::PoseError> err;
  if (gt) err = geometry::pose_error(*T, *gt);

  if (a.json) {
    nlohmann::json j;
    j["request_id"] = resp.request_id();
    std::string pose_json;
    google::protobuf::util::JsonPrintOptions json_options;
    json_options.preserve_proto_field_names = true;  // the .proto's names: T_cam_cloud, translation_m, ...
    json_options.always_print_primitive_fields = true;
    (void)google::protobuf::util::MessageToJsonString(resp, &pose_json, json_options);
    j["response"] = nlohmann::json::parse(pose_json);
    j["client_latency_ms"] = ms;
    if (err) j["error"] = {{"rte_m", err->rte_m}, {"rre_deg", err->rre_deg}};
    std::cout << j.dump(2) << "\n";
  } else {
    std::printf(
        "request %s: engine %s, batch %u, depth prior %s, %.1f ms (server %.1f ms: queue %.1f, decode %.1f, "
        "prepare %.1f, compute %.1f)\n",
        resp.request_id().c_str(), resp.engine().c_str(), resp.batch_size(),
        resp.depth_from_cache() ? "from cache" : "decoded", ms, ms_of(resp.timings().total_us()),
        ms_of(resp.timings().queue_us()), ms_of(resp.timings().decode_us()),
        ms_of(resp.timings().prepare_us()), ms_of(resp.timings().compute_us()));
    print_pose(*T);
    std::printf("fitness %.3f, confident %s", resp.fitness(), resp.confident() ? "yes" : "no");
    if (!resp.confident() && !resp.uncertain_reason().empty())
      std::printf(" (%s)", resp.uncertain_reason().substr(0, 64).c_str());
    if (resp.has_agreement()) std::printf(" (prior agreement %.3f)", resp.agreement());
    std::printf(", iterations %d\n", resp.iterations());
    if (!resp.diagnostics().empty()) {
      const std::map<std::string, double> sorted(resp.diagnostics().begin(), resp.diagnostics().end());
      std::printf("diagnostics:");
      for (const auto& [name, value] : sorted) std::printf(" %s=%.4g", name.c_str(), value);
      std::printf("\n");
    }
    if (err)
      std::printf("error against the ground truth: RTE %.3f m, RRE %.3f deg\n", err->rte_m, err->rre_deg);
  }
  if (!a.overlay.empty()) {
    const auto pic = client::overlay(image, camera, cloud, *T, gt);
    if (auto w = data::write_png(a.overlay, pic); !w) return fail(w.error().message);
    if (!a.json) std::printf("overlay written to %s\n", a.overlay.c_str());
  }
  return 0;
}

struct PutArgs {
  SampleArgs sample;
  std::string key, depth, confidence, confidence_kind = "uncertainty";
};

// Uploads a depth prior under a key: from .npy files, or the prior of a protocol sample (as register sends
// it).
int cmd_put_depth(const Common& c, const PutArgs& a) {
  v1::PutDepthPriorRequest put;
  put.set_key(a.key);
  if (!a.depth.empty()) {
    if (auto st = client::read_npy_prior(a.depth, a.confidence, a.confidence_kind, put.mutable_prior()); !st)
      return fail(st.error().message);
  } else {
    auto s = load_sample(a.sample);
    if (!s) return fail(s.error().message);
    if (s->input.prior.empty()) return fail("the sample has no depth prior");
    api::encode_depth_prior(*s->input.prior, put.mutable_prior());
  }
  int worst = 0;
  for (const auto& server : c.servers) {
    auto stub = v1::Registration::NewStub(c.channel(server));
    grpc::ClientContext ctx;
    c.prepare(ctx);
    v1::PutDepthPriorResponse resp;
    const auto st = stub->PutDepthPrior(&ctx, put, &resp);
    if (!st.ok()) {
      std::fprintf(stderr, "i2p-client: PutDepthPrior to %s failed: %s: %s\n", server.c_str(),
                   api::status_code_name(static_cast<int>(st.error_code())).c_str(),
                   st.error_message().c_str());
      worst = 3;
      continue;
    }
    std::printf("%s: stored '%s' (%ux%u, %llu bytes in the cache)\n", server.c_str(), resp.key().c_str(),
                resp.width(), resp.height(), static_cast<unsigned long long>(resp.cached_bytes()));
  }
  return worst;
}

struct BenchArgs {
  SampleArgs sample;
  std::string data = "synthetic";
  int count = 8;
  std::string arrival = "constant";
  std::string json_out, csv_out, image_format = "raw";
  bool depth_by_key = false;
  std::string engine;
};

int cmd_bench(const Common& c, const BenchArgs& a, client::BenchOptions o) {
  o.servers = c.servers;
  o.timeout_ms = c.timeout_ms;
  o.max_message_bytes = c.max_bytes();
  o.security = c.security;
  o.arrival = a.arrival == "poisson" ? client::Arrival::kPoisson : client::Arrival::kConstant;
  SampleArgs sa = a.sample;
  if (a.data == "kitti" && sa.kitti_root.empty()) return fail("--data kitti needs --kitti-root");
  if (a.data == "nuscenes" && sa.nuscenes_root.empty()) return fail("--data nuscenes needs --nuscenes-root");
  if (a.data != "kitti") sa.kitti_root.clear();
  if (a.data != "nuscenes") sa.nuscenes_root.clear();
  if (a.data == "nuscenes") sa.nuscenes_sample.clear();  // every sample, cycled
  auto src = open_source(sa, a.count);
  if (!src) return fail(src.error().message);
  const size_t n = std::min<size_t>((*src)->size(), static_cast<size_t>(std::max(1, a.count)));
  std::vector<v1::RegisterRequest> requests;
  const auto encoding = a.image_format == "png" ? api::ImageEncoding::kPng : api::ImageEncoding::kRaw;
  auto stub = v1::Registration::NewStub(c.channel(c.servers.front()));
  for (size_t i = 0; i < n; ++i) {
    auto s = (*src)->sample(i);
    if (!s) return fail(s.error().message);
    auto req = api::make_request(s->input, encoding, !a.depth_by_key);
    req.set_request_id(s->input.id.empty() ? s->frame_id : s->input.id);
    if (!a.engine.empty()) req.set_engine(a.engine);
    if (a.depth_by_key && !s->input.prior.empty()) {
      // Upload the map once to every server; the requests then name it.
      v1::PutDepthPriorRequest put;
      put.set_key("bench-" + (*src)->data_name() + "-" + std::to_string(a.sample.seed) + "-" +
                  std::to_string(i));
      api::encode_depth_prior(*s->input.prior, put.mutable_prior());
      for (const auto& server : c.servers) {
        auto s2 = v1::Registration::NewStub(c.channel(server));
        grpc::ClientContext ctx;
        c.prepare(ctx);
        v1::PutDepthPriorResponse resp;
        const auto st = s2->PutDepthPrior(&ctx, put, &resp);
        if (!st.ok()) return fail("PutDepthPrior to " + server + ": " + st.error_message());
      }
      req.set_depth_key(put.key());
    }
    requests.push_back(std::move(req));
  }
  if (requests.empty()) return fail("bench: the data source has no samples");
  const size_t bytes = requests.front().ByteSizeLong();
  std::fprintf(stderr, "bench: %zu distinct %s requests of %.2f MiB, concurrency %d, connections %d, %s\n",
               requests.size(), a.data.c_str(), static_cast<double>(bytes) / (1 << 20), o.concurrency,
               o.connections,
               o.duration_s > 0 ? ("for " + fmt_number(o.duration_s) + " s").c_str()
                                : (std::to_string(o.requests) + " calls").c_str());
  const bool tty = isatty(STDERR_FILENO);
  auto report = client::run_bench(requests, o, [&](const client::BenchReport& r) {
    if (tty) std::fprintf(stderr, "\r%s   ", client::progress_line(r).c_str());
  });
  if (tty) std::fprintf(stderr, "\n");
  if (!report) return fail(report.error().message);
  std::cout << client::format_summary(*report);
  if (!a.json_out.empty()) {
    std::ofstream f(a.json_out);
    f << client::report_json(*report) << "\n";
    if (!f) return fail("could not write " + a.json_out);
  }
  if (!a.csv_out.empty())
    if (auto st = client::write_csv(a.csv_out, *report); !st) return fail(st.error().message);
  return report->ok == report->requests ? 0 : 4;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"i2p-client: query and load-test an i2p-server"};
  app.require_subcommand(1);
  Common common;
  auto add_common = [&](CLI::App* sub) {
    sub->add_option("--server", common.servers, "host:port (repeat for several servers)")
        ->capture_default_str();
    sub->add_option("--timeout-ms", common.timeout_ms, "Deadline of every call")->capture_default_str();
    sub->add_option("--max-message-mb", common.max_message_mb, "Message size limit (MiB)")
        ->capture_default_str();
    auto& f = common.security_files;
    sub->add_flag("--tls", f.tls, "TLS, the server verified against the system's roots");
    sub->add_option("--tls-ca", f.ca, "TLS, the server's certificate verified against this PEM CA");
    sub->add_option("--tls-cert", f.cert, "PEM client certificate (mTLS, with --tls-key)");
    sub->add_option("--tls-key", f.key, "PEM private key of --tls-cert");
    sub->add_option("--tls-server-name", f.server_name,
                    "Name expected in the server's certificate (default: the host)");
    sub->add_option("--token-file", f.token_file,
                    "File holding the bearer token (default: $I2P_TOKEN when set)");
  };
  auto add_sample = [](CLI::App* sub, SampleArgs& s) {
    sub->add_option("--kitti-root", s.kitti_root, "KITTI root (training/ or sequences/)");
    sub->add_option("--frame", s.frame, "KITTI frame id (e.g. 000010)");
    sub->add_option("--nuscenes-root", s.nuscenes_root,
                    "nuScenes devkit root (<version>/, samples/, sweeps/)");
    sub->add_option("--version", s.nuscenes_version, "nuScenes tables' folder")->capture_default_str();
    sub->add_option("--sample", s.nuscenes_sample, "nuScenes sample token (default: the first sample)");
    sub->add_option("--prior", s.prior, "simulated (from the LiDAR) or npy (depth/ID.npy beside the data)")
        ->check(CLI::IsMember({"simulated", "npy"}))
        ->capture_default_str();
    sub->add_option("--perturb-seed", s.perturb_seed,
                    "Seed of the protocol's perturbation (KITTI, nuScenes)");
    sub->add_option("--seed", s.seed, "Synthetic scene seed (as i2p-synth --seed)");
    sub->add_option("--prior-level", s.prior_level, "Simulated prior: default or poor")
        ->capture_default_str();
  };

  auto* health =
      app.add_subcommand("health", "grpc.health.v1 Check of every --server (exit 0 when all SERVING)");
  add_common(health);
  auto* info = app.add_subcommand("info", "GetServerInfo: engines, batching, limits");
  add_common(info);

  RegisterArgs ra;
  auto* reg = app.add_subcommand("register", "Register one image / point-cloud pair and print the pose");
  add_common(reg);
  add_sample(reg, ra.sample);
  reg->add_option("--synthetic", ra.sample.synthetic, "Index of a synthetic scene (with --seed)");
  reg->add_option("--image", ra.files.image, "Image file (PNG/JPEG)");
  reg->add_option("--cloud", ra.files.cloud, "Point cloud (.bin KITTI float32 xyzi, or .pcd)");
  reg->add_option("--calib", ra.files.calib, "KITTI calibration file (intrinsics from P2)");
  reg->add_option(
         "--cloud-axes", ra.files.cloud_axes,
         "Axes of the --cloud file: camera (x right, y down; sent as is) or lidar (x forward, y left, "
         "z up; turned into camera axes for the engines, the pose composed back)")
      ->check(CLI::IsMember({"camera", "lidar"}))
      ->capture_default_str();
  reg->add_option("--intrinsics", ra.files.intrinsics, "fx,fy,cx,cy at the image's size");
  reg->add_option(
      "--scanner-origin", ra.files.scanner_origin,
      "Where the scanner of --cloud sat, in the camera frame: x,y,z in metres, or calib (from the "
      "--calib file's LiDAR-to-camera-2 transform). For one scan; omit it for maps");
  reg->add_option("--scanner-top-deg", ra.files.scanner_top_deg,
                  "Elevation of the scanner's highest beam above its horizontal, degrees (KITTI's HDL-64E: "
                  "2.0); sent with --scanner-origin for engines that use the scanner's reach");
  reg->add_option("--depth", ra.files.depth, "Depth prior .npy (metres)");
  reg->add_option("--confidence", ra.files.confidence, "Confidence .npy of --confidence-kind");
  reg->add_option("--confidence-kind", ra.files.confidence_kind,
                  "uncertainty (UniDepthV2) or confidence ([0, 1])")
      ->check(CLI::IsMember({"uncertainty", "confidence"}))
      ->capture_default_str();
  reg->add_option("--depth-key", ra.depth_key, "Name a depth prior stored on the server instead");
  reg->add_option("--engine", ra.engine, "Engine (default: the server's)");
  reg->add_option("--image-format", ra.image_format, "raw or png")->check(CLI::IsMember({"raw", "png"}));
  reg->add_flag("--json", ra.json, "Print the response as JSON");
  reg->add_option("--overlay", ra.overlay,
                  "Write the cloud projected with the estimated pose (and the truth) as PNG");

  PutArgs pa;
  auto* put =
      app.add_subcommand("put-depth", "Upload a depth prior under a key (PutDepthPrior) to every --server");
  add_common(put);
  add_sample(put, pa.sample);
  put->add_option("--key", pa.key, "Key (empty: the server names it by content and prints the key)");
  put->add_option("--synthetic", pa.sample.synthetic,
                  "Upload the prior of this synthetic scene (with --seed)");
  put->add_option("--depth", pa.depth, "Depth prior .npy (metres)");
  put->add_option("--confidence", pa.confidence, "Confidence .npy of --confidence-kind");
  put->add_option("--confidence-kind", pa.confidence_kind, "uncertainty (UniDepthV2) or confidence ([0, 1])")
      ->check(CLI::IsMember({"uncertainty", "confidence"}))
      ->capture_default_str();

  BenchArgs ba;
  client::BenchOptions bo;
  auto* bench = app.add_subcommand("bench", "Load test: many Register calls, latency and throughput");
  add_common(bench);
  add_sample(bench, ba.sample);
  bench->add_option("--data", ba.data, "synthetic, kitti (--kitti-root) or nuscenes (--nuscenes-root)")
      ->check(CLI::IsMember({"synthetic", "kitti", "nuscenes"}))
      ->capture_default_str();
  bench->add_option("--count", ba.count, "Distinct samples (cycled)")->capture_default_str();
  bench->add_option("--concurrency,-c", bo.concurrency, "Callers, one call in flight each")
      ->capture_default_str();
  bench->add_option("--connections", bo.connections, "gRPC channels (TCP connections)")
      ->capture_default_str();
  bench->add_option("--rps", bo.rps, "Open-loop request rate (0 = closed loop)")->capture_default_str();
  bench->add_option("--arrival", ba.arrival, "constant or poisson (with --rps)")
      ->check(CLI::IsMember({"constant", "poisson"}))
      ->capture_default_str();
  auto* dur = bench->add_option("--duration", bo.duration_s, "Seconds to run");
  auto* nreq = bench->add_option("--requests", bo.requests, "Calls to measure");
  dur->excludes(nreq);
  bench->add_option("--warmup", bo.warmup, "Calls made first and not measured")->capture_default_str();
  bench->add_flag("--depth-by-key", ba.depth_by_key, "Upload the depth priors once, then name them by key");
  bench->add_flag("--stream", bo.stream, "Each caller sends its calls as frames of one RegisterStream");
  bench->add_option("--engine", ba.engine, "Engine (default: the server's)");
  bench->add_option("--image-format", ba.image_format, "raw or png")->check(CLI::IsMember({"raw", "png"}));
  bench->add_option("--json", ba.json_out, "Write the summary as JSON");
  bench->add_option("--csv", ba.csv_out, "Write one row per call");

  CLI11_PARSE(app, argc, argv);
  std::signal(SIGPIPE, SIG_IGN);  // a peer (Redis, a client) going away must be an error, not the end
  i2p::api::tune_allocator_for_large_messages();
  if (common.servers.empty()) return fail("--server: at least one address", 2);
  auto security = client::load_security(common.security_files);
  if (!security) return fail(security.error().message, 2);
  common.security = std::move(*security);
  if (*health) return cmd_health(common);
  if (*info) return cmd_info(common);
  if (*reg) return cmd_register(common, ra);
  if (*put) return cmd_put_depth(common, pa);
  if (*bench) {
    if (bo.duration_s <= 0 && bo.requests <= 0) bo.requests = 100;
    return cmd_bench(common, ba, bo);
  }
  return 0;
}
