// Writes the fuzz targets' seed corpus (tests/fuzz/corpus/<target>/): small valid inputs of each format, made
// from the project's own encoders and its synthetic data, so that the fuzzers start inside the formats.
#include <filesystem>
#include <fstream>
#include <string>

#include "fuzz_common.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/npy.hpp"
#include "i2p/data/random.hpp"
#include "i2p/model/config.hpp"

namespace fs = std::filesystem;
using namespace i2p;

namespace {

void put(const fs::path& dir, const std::string& name, const std::string& bytes) {
  fs::create_directories(dir);
  std::ofstream(dir / name, std::ios::binary) << bytes;
}
template <typename Bytes>
std::string str(const Bytes& b) {
  return std::string(reinterpret_cast<const char*>(b.data()), b.size());
}

// A small scene at the fuzz protocol's input size: a ramp of depths, a cloud on two walls.
data::RegistrationInput small_input() {
  const auto& p = i2p_fuzz::protocol();
  data::RegistrationInput in;
  in.id = "seed";
  in.image = {p.crop_width, p.crop_height,
              std::vector<std::uint8_t>(static_cast<size_t>(p.crop_width * p.crop_height * 3))};
  for (size_t i = 0; i < in.image.rgb.size(); ++i) in.image.rgb[i] = static_cast<std::uint8_t>(i * 7);
  in.camera = {20.0, 20.0, p.crop_width / 2.0, p.crop_height / 2.0, p.crop_width, p.crop_height};
  data::DepthPrior prior;
  prior.depth_m = data::GridF(p.crop_width, p.crop_height);
  prior.confidence = data::GridF(p.crop_width, p.crop_height, 0.8f);
  for (size_t i = 0; i < prior.depth_m.size(); ++i)
    prior.depth_m.values[i] = 5.0f + 0.05f * static_cast<float>(i % 97);
  in.prior = std::move(prior);
  data::Rng rng(3);
  in.cloud.xyz_m.resize(3, 300);
  for (int i = 0; i < 300; ++i)
    in.cloud.xyz_m.col(i) << static_cast<float>(rng.uniform(-6, 6)), static_cast<float>(rng.uniform(-2, 1)),
        static_cast<float>(i % 2 ? 8.0 : rng.uniform(3, 12));
  return in;
}

}  // namespace

int main(int argc, char** argv) {
  const fs::path out = argc > 1 ? argv[1] : "corpus";
  const auto in = small_input();
  put(out / "fuzz_npy", "f4_2d.npy", str(data::encode_npy({2, 3}, {1, 2, 3, 4, 5, 6})));
  put(out / "fuzz_npy", "f4_4d.npy", str(data::encode_npy({1, 1, 2, 2}, {1, 2, 3, 4})));
  auto raw = api::make_request(in, api::ImageEncoding::kRaw, true);
  put(out / "fuzz_register_request", "raw_with_prior.pb", raw.SerializeAsString());
  auto png = api::make_request(in, api::ImageEncoding::kPng, false);
  png.set_depth_key("seed-key");
  png.set_engine("geometric");
  put(out / "fuzz_register_request", "png_by_key.pb", png.SerializeAsString());
  auto npy = raw;
  npy.mutable_depth_prior()->mutable_depth_m()->set_npy(
      str(data::encode_npy({in.prior->depth_m.height, in.prior->depth_m.width}, in.prior->depth_m.values)));
  npy.mutable_initial_guess()->mutable_rotation()->set_w(1);
  npy.mutable_scanner_origin_cam_m()->set_z(-0.27);
  put(out / "fuzz_register_request", "npy_prior.pb", npy.SerializeAsString());
  v1::PutDepthPriorRequest up;
  up.set_key("seed-key");
  api::encode_depth_prior(*in.prior, up.mutable_prior());
  put(out / "fuzz_put_prior", "raw.pb", up.SerializeAsString());
  up.mutable_prior()->set_confidence_kind(v1::CONFIDENCE_KIND_UNIDEPTH_UNCERTAINTY);
  up.mutable_prior()->mutable_confidence()->set_npy(
      str(data::encode_npy({16, 32}, std::vector<float>(512, 0.5f))));
  put(out / "fuzz_put_prior", "npy_uncertainty.pb", up.SerializeAsString());
  put(out / "fuzz_image", "small.png", str(data::encode_png(in.image)));
  put(out / "fuzz_kitti_calib", "object.txt",
      "P0: 500 0 320 0 0 500 120 0 0 0 1 0\nP1: 500 0 320 -50 0 500 120 0 0 0 1 0\n"
      "P2: 500 0 320 10 0 500 120 0.5 0 0 1 0.01\nP3: 500 0 320 -40 0 500 120 0.5 0 0 1 0.01\n"
      "R0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: 0 -1 0 0.05 0 0 -1 -0.08 1 0 0 -0.3\n"
      "Tr_imu_to_velo: 1 0 0 -0.8 0 1 0 0.3 0 0 1 -0.9\n");
  put(out / "fuzz_kitti_calib", "odometry.txt",
      "P0: 500 0 320 0 0 500 120 0 0 0 1 0\nP1: 500 0 320 -50 0 500 120 0 0 0 1 0\n"
      "P2: 500 0 320 10 0 500 120 0.5 0 0 1 0.01\nP3: 500 0 320 -40 0 500 120 0.5 0 0 1 0.01\n"
      "Tr: 0 -1 0 0.05 0 0 -1 -0.08 1 0 0 -0.3\n");
  std::string xyzi;
  for (int i = 0; i < 200; ++i) {
    const float p[4] = {static_cast<float>(i % 20), static_cast<float>(i / 20), 1.5f, 0.3f};
    xyzi.append(reinterpret_cast<const char*>(p), sizeof p);
  }
  put(out / "fuzz_velodyne", "xyzi.bin", xyzi);
  put(out / "fuzz_server_config", "server.ini",
      "engine = geometric\nmax-batch = 8\nmax-queue = 128\nlanes = 2\nlisten = 127.0.0.1:0\n"
      "metrics-listen = \"\"\ndepth-cache-mb = 64\ndrain-grace-s = 1\n[ignored]\n");
  put(out / "fuzz_model_config", "paper.txt", model::ModelConfig::paper().to_text());
  return 0;
}
