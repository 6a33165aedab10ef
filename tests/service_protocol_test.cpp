// The server's input geometry preset (`--protocol`): a nuScenes-protocol server takes the paper's 320x160
// nuScenes inputs and says so in GetServerInfo; a KITTI-protocol one refuses them by name.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "i2p/api/convert.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/service/command_line.hpp"
#include "i2p/synth/nuscenes_writer.hpp"
#include "service_harness.hpp"

using namespace i2p;
using namespace i2p_service_test;
namespace fs = std::filesystem;

namespace {

// One synthetic nuScenes sample in the paper's nuScenes protocol, made once.
const data::Sample& nuscenes_sample() {
  static const data::Sample s = [] {
    const fs::path root = fs::temp_directory_path() / ("i2p_service_nuscenes_" + std::to_string(::getpid()));
    synth::NuscenesSynthSettings settings;
    settings.samples_per_scene = 1;
    if (!synth::write_nuscenes_dataset(root, 1, 31, settings, 1).ok())
      throw std::runtime_error("writing the layout failed");
    eval::NuscenesSourceOptions o;
    o.root = root;
    o.prior = eval::PriorSource::kNpy;
    auto source = eval::make_nuscenes_source(o);
    if (!source) throw std::runtime_error(source.error().message);
    auto sample = (*source)->sample(0);
    fs::remove_all(root);
    if (!sample) throw std::runtime_error(sample.error().message);
    return *sample;
  }();
  return s;
}

}  // namespace

TEST(ServiceProtocol, NuscenesServerTakesThePapersNuscenesInput) {
  service::ServerOptions o;
  o.protocol = data::ProtocolSettings::nuscenes();
  o.protocol_name = "nuscenes";
  Harness h(o);
  grpc::ClientContext ctx;
  v1::ServerInfo info;
  ASSERT_TRUE(h.stub->GetServerInfo(&ctx, {}, &info).ok());
  EXPECT_EQ(info.protocol(), "nuscenes");
  EXPECT_EQ(info.input_width(), 320u);
  EXPECT_EQ(info.input_height(), 160u);
  EXPECT_DOUBLE_EQ(info.image_scale(), 0.2);

  const auto& s = nuscenes_sample();
  ASSERT_EQ(s.input.image.width, 320);
  auto req = api::make_request(s.input, api::ImageEncoding::kRaw, true);
  req.set_request_id("nus-0");
  v1::RegisterResponse resp;
  const auto status = h.call(req, &resp);
  ASSERT_TRUE(status.ok()) << status.error_message();
  const auto seen = h.engine->last();
  EXPECT_EQ(seen.image, std::make_pair(320, 160));
  EXPECT_EQ(seen.prior, std::make_pair(320, 160));
  EXPECT_EQ(seen.points, 40960);
}

TEST(ServiceProtocol, KittiServerRefusesTheNuscenesInputByName) {
  Harness h;  // the default protocol: KITTI's 512x160
  auto req = api::make_request(nuscenes_sample().input, api::ImageEncoding::kRaw, true);
  req.set_request_id("nus-1");
  v1::RegisterResponse resp;
  const auto status = h.call(req, &resp);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("image"), std::string::npos) << status.error_message();
}

TEST(ServiceProtocol, CommandLineChoosesThePreset) {
  const char* argv[] = {"i2p-server", "--protocol", "nuscenes"};
  auto parsed = service::parse_server_command_line(3, argv);
  ASSERT_TRUE(parsed.config.has_value()) << parsed.output;
  EXPECT_EQ(parsed.config->options.protocol_name, "nuscenes");
  EXPECT_EQ(parsed.config->options.protocol.crop_width, 320);
  EXPECT_DOUBLE_EQ(parsed.config->options.protocol.image_scale, 0.2);
  const char* bad[] = {"i2p-server", "--protocol", "waymo"};
  auto refused = service::parse_server_command_line(3, bad);
  EXPECT_FALSE(refused.config.has_value());
  EXPECT_NE(refused.output.find("--protocol"), std::string::npos) << refused.output;
}
