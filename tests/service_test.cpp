// The service through a real gRPC channel on loopback: round trips, batching, admission, deadlines,
// validation messages, streams, metrics and draining (the depth-prior cache: service_cache_test.cpp).
#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <regex>
#include <set>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "i2p/api/convert.hpp"
#include "i2p/client/client.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/service/server.hpp"
#include "i2p/synth/generator.hpp"
#include "service_harness.hpp"

namespace {

using namespace i2p;
using namespace i2p_service_test;
namespace v1 = ::i2p::v1;
using ::testing::HasSubstr;

TEST(Service, OracleRoundTripsTheProtocolPose) {
  Harness h;
  h.truth.put("s0", sample().T_cam_cloud_gt);
  auto req = request("s0");
  req.set_engine("oracle");
  v1::RegisterResponse resp;
  const auto st = h.call(req, &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  auto T = api::from_proto(resp.t_cam_cloud(), "pose");
  ASSERT_TRUE(T.ok());
  EXPECT_TRUE(T->is_approx(sample().T_cam_cloud_gt, 1e-6));
  // The 4x4 agrees with the quaternion + translation.
  ASSERT_EQ(resp.t_cam_cloud().matrix_size(), 16);
  const Eigen::Matrix4d M = sample().T_cam_cloud_gt.matrix();
  for (int i = 0; i < 16; ++i) EXPECT_NEAR(resp.t_cam_cloud().matrix(i), M(i / 4, i % 4), 1e-6);
  EXPECT_EQ(resp.request_id(), "s0");
  EXPECT_EQ(resp.engine(), "oracle");
  EXPECT_EQ(resp.batch_size(), 1u);
  EXPECT_TRUE(resp.confident());
  EXPECT_FALSE(resp.has_agreement());  // the oracle's flag rests on no prior agreement
  EXPECT_FALSE(resp.depth_from_cache());
  EXPECT_GT(resp.timings().total_us(), 0);
  EXPECT_GE(resp.timings().total_us(), resp.timings().decode_us() + resp.timings().compute_us());
}

TEST(Service, FullSizeInputsArePreparedLikeTheProtocol) {
  // A whole frame (1242x375 image and prior, the full scan in camera axes) becomes a 512x160 input with K
  // scaled and shifted, and a 40,960-point cloud.
  auto frame = synth::make_synthetic_frame(3);
  data::RegistrationInput in;
  in.id = "full";
  in.image = frame.image;
  in.camera = frame.camera;
  in.prior = frame.prior.prior;
  in.cloud = {frame.T_cam_velo.apply(frame.cloud_velo.xyz_m), frame.cloud_velo.intensity};
  in.scanner_origin_cam_m = frame.T_cam_velo.translation_m();
  in.scanner_top_elevation_deg = 2.0;
  Harness h;
  v1::RegisterResponse resp;
  const auto st = h.call(api::make_request(in, api::ImageEncoding::kPng, true), &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  ASSERT_TRUE(resp.has_agreement());
  EXPECT_DOUBLE_EQ(resp.agreement(), 0.75);
  // The engine's diagnostics reach the client by name.
  ASSERT_EQ(resp.diagnostics().size(), 2u);
  EXPECT_DOUBLE_EQ(resp.diagnostics().at("prior_pixel_noise_log"), 0.018);
  EXPECT_DOUBLE_EQ(resp.diagnostics().at("other"), 1.0);
  ASSERT_TRUE(
      h.engine->last().scanner.has_value());  // passed through unchanged (the camera frame is not resized)
  EXPECT_TRUE(h.engine->last().scanner->isApprox(frame.T_cam_velo.translation_m(), 1e-12));
  EXPECT_EQ(h.engine->last().scanner_top_deg, std::optional<double>(2.0));
  in.scanner_origin_cam_m.reset();
  in.scanner_top_elevation_deg.reset();
  ASSERT_TRUE(h.call(api::make_request(in, api::ImageEncoding::kPng, true), &resp).ok());
  EXPECT_FALSE(h.engine->last().scanner.has_value());
  EXPECT_FALSE(h.engine->last().scanner_top_deg.has_value());
  EXPECT_EQ(h.engine->last().image, std::make_pair(512, 160));
  EXPECT_EQ(h.engine->last().prior, std::make_pair(512, 160));
  EXPECT_EQ(h.engine->last().points, 40960);
  const auto expected = frame.camera.scaled_to(621, 188).cropped((621 - 512) / 2, (188 - 160) / 2, 512, 160);
  EXPECT_NEAR(h.engine->last().camera.fx, expected.fx, 1e-9);
  EXPECT_NEAR(h.engine->last().camera.cx, expected.cx, 1e-9);
  EXPECT_NEAR(h.engine->last().camera.cy, expected.cy, 1e-9);
}

TEST(Service, ConcurrentRequestsAreBatched) {
  service::ServerOptions o;
  o.max_batch = 8;
  o.lanes = 1;
  Harness h(o);
  h.engine->hold();
  v1::RegisterResponse first_resp;
  std::thread first([&] { (void)h.call(request("b-first", false), &first_resp); });
  ASSERT_TRUE(h.engine->wait_batches(1));
  // While the lane is busy the others queue up; released, they run as one batch.
  std::vector<std::thread> callers;
  std::vector<v1::RegisterResponse> resp(5);
  std::vector<grpc::Status> st(5);
  for (int i = 0; i < 5; ++i)
    callers.emplace_back([&, i] { st[i] = h.call(request("b" + std::to_string(i), false), &resp[i]); });
  for (int k = 0; k < polls(200) && h.server->state().ready_requests < 5; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  h.engine->release();
  first.join();
  for (auto& t : callers) t.join();
  EXPECT_EQ(first_resp.batch_size(), 1u);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(st[i].ok()) << st[i].error_message();
    EXPECT_EQ(resp[i].batch_size(), 5u);
  }
  const std::string text = h.metrics->text();
  EXPECT_EQ(metric_value(text, "i2p_batch_size_count"), 2);
  EXPECT_EQ(metric_value(text, "i2p_batch_size_sum"), 6);
}

TEST(Service, MaxQueueDelayGathersABatch) {
  service::ServerOptions o;
  o.max_batch = 4;
  o.max_queue_delay_us = static_cast<std::int64_t>(2e6 * time_scale());  // the batch fills long before this
  Harness h(o);
  std::vector<std::thread> callers;
  std::vector<v1::RegisterResponse> resp(4);
  for (int i = 0; i < 4; ++i)
    callers.emplace_back([&, i] { (void)h.call(request("d" + std::to_string(i), false), &resp[i]); });
  for (auto& t : callers) t.join();
  for (const auto& r : resp) EXPECT_EQ(r.batch_size(), 4u);
}

TEST(Service, FullQueueAnswersUnavailableAtOnce) {
  service::ServerOptions o;
  o.max_batch = 1;
  o.max_queue = 2;
  Harness h(o);
  h.engine->hold();
  std::vector<std::thread> callers;
  std::vector<grpc::Status> st(3);
  v1::RegisterResponse r0, r1, r2;
  callers.emplace_back([&] { st[0] = h.call(request("q0", false), &r0); });
  ASSERT_TRUE(h.engine->wait_batches(1));  // q0 computing, out of the queue
  callers.emplace_back([&] { st[1] = h.call(request("q1", false), &r1); });
  callers.emplace_back([&] { st[2] = h.call(request("q2", false), &r2); });
  for (int k = 0; k < polls(200) && h.server->state().queue_depth < 2; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(h.server->state().queue_depth, 2);
  v1::RegisterResponse r3;
  const auto t0 = std::chrono::steady_clock::now();
  const auto full = h.call(request("q3", false), &r3);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(full.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(full.error_message(), HasSubstr("queue full"));
  EXPECT_LT(ms, 2000);
  h.engine->release();
  for (auto& t : callers) t.join();
  for (const auto& s : st) EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_FALSE(h.engine->computed("q3"));
}

TEST(Service, ExpiredDeadlineIsNeverComputed) {
  service::ServerOptions o;
  o.max_batch = 1;
  Harness h(o);
  h.engine->hold();
  v1::RegisterResponse r0, r1;
  grpc::Status s0;
  std::thread first([&] { s0 = h.call(request("busy", false), &r0); });
  ASSERT_TRUE(h.engine->wait_batches(1));
  const auto late = h.call(request("late", false), &r1, std::chrono::milliseconds(200));
  EXPECT_EQ(late.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  h.engine->release();
  first.join();
  EXPECT_TRUE(s0.ok());
  // The lane saw "late" only after its deadline: dropped, not computed, counted as DEADLINE_EXCEEDED.
  for (int k = 0; k < polls(100) && h.server->state().inflight_requests > 0; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(h.engine->computed("late"));
  EXPECT_EQ(
      metric_value(h.metrics->text(),
                   "i2p_requests_total{caller=\"anonymous\",code=\"DEADLINE_EXCEEDED\",method=\"Register\"}"),
      1);
}

struct BadCase {
  std::string name;
  std::function<void(v1::RegisterRequest&)> mutate;
  grpc::StatusCode code;
  std::string message;
};

TEST(Service, BadInputsGetTheirStatusAndAPreciseMessage) {
  Harness h;
  const std::vector<BadCase> cases = {
      {"empty cloud", [](auto& r) { r.mutable_cloud()->clear_data(); }, grpc::StatusCode::INVALID_ARGUMENT,
       "cloud.data: empty"},
      {"non-finite point",
       [](auto& r) {
         std::string d = r.cloud().data();
         const float nan = std::numeric_limits<float>::quiet_NaN();
         std::memcpy(d.data() + 12 * 5 + 4, &nan, 4);  // xyz: 12 bytes per point
         r.mutable_cloud()->set_data(d);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "point 5 has a non-finite value"},
      {"byte count", [](auto& r) { r.mutable_cloud()->mutable_data()->append("abcd"); },
       grpc::StatusCode::INVALID_ARGUMENT, "not a multiple of 12 (3 float32 per point)"},
      {"layout", [](auto& r) { r.mutable_cloud()->set_layout(v1::POINT_LAYOUT_UNSPECIFIED); },
       grpc::StatusCode::INVALID_ARGUMENT, "cloud.layout"},
      {"missing image", [](auto& r) { r.clear_image(); }, grpc::StatusCode::INVALID_ARGUMENT,
       "image: missing"},
      {"undecodable image", [](auto& r) { r.mutable_image()->set_encoded("not a png"); },
       grpc::StatusCode::INVALID_ARGUMENT, "image.encoded: 9 bytes could not be decoded"},
      {"raw size", [](auto& r) { r.mutable_image()->mutable_raw()->mutable_rgb()->resize(100); },
       grpc::StatusCode::INVALID_ARGUMENT, "image.raw.rgb: 100 bytes, expected"},
      {"missing intrinsics", [](auto& r) { r.clear_intrinsics(); }, grpc::StatusCode::INVALID_ARGUMENT,
       "intrinsics: missing"},
      {"principal point", [](auto& r) { r.mutable_intrinsics()->set_cx(1300); },
       grpc::StatusCode::INVALID_ARGUMENT, "intrinsics.cx: 1300"},
      {"focal length", [](auto& r) { r.mutable_intrinsics()->set_fy(0); }, grpc::StatusCode::INVALID_ARGUMENT,
       "fx and fy must be positive"},
      {"prior size",
       [](auto& r) {
         auto* raw = r.mutable_depth_prior()->mutable_depth_m()->mutable_raw();
         raw->set_width(256);
         raw->mutable_data()->resize(raw->data().size() / 2);
         auto* c = r.mutable_depth_prior()->mutable_confidence()->mutable_raw();
         c->set_width(256);
         c->mutable_data()->resize(c->data().size() / 2);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "depth_prior: the map is 256x160 but the image is 512x160"},
      {"prior bytes",
       [](auto& r) { r.mutable_depth_prior()->mutable_depth_m()->mutable_raw()->mutable_data()->resize(8); },
       grpc::StatusCode::INVALID_ARGUMENT, "depth_prior.depth_m.raw.data: 8 bytes"},
      {"confidence kind",
       [](auto& r) { r.mutable_depth_prior()->set_confidence_kind(v1::CONFIDENCE_KIND_UNSPECIFIED); },
       grpc::StatusCode::INVALID_ARGUMENT, "depth_prior.confidence_kind"},
      {"negative depth",
       [](auto& r) {
         const float neg = -3.f;
         std::memcpy(r.mutable_depth_prior()->mutable_depth_m()->mutable_raw()->mutable_data()->data(), &neg,
                     4);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "pixel (0, 0) is negative"},
      {"unknown engine", [](auto& r) { r.set_engine("nope"); }, grpc::StatusCode::NOT_FOUND,
       "engine 'nope': unknown"},
      {"unknown key", [](auto& r) { r.set_depth_key("missing-map"); }, grpc::StatusCode::NOT_FOUND,
       "depth_key 'missing-map': not in the depth cache"},
      {"bad key", [](auto& r) { r.set_depth_key("../etc/passwd"); }, grpc::StatusCode::INVALID_ARGUMENT,
       "depth_key '../etc/passwd'"},
      {"initial guess", [](auto& r) { r.mutable_initial_guess()->mutable_rotation()->set_w(0); },
       grpc::StatusCode::INVALID_ARGUMENT, "initial_guess.rotation: the quaternion is zero"},
      {"scanner origin not finite",
       [](auto& r) { r.mutable_scanner_origin_cam_m()->set_y(std::numeric_limits<double>::infinity()); },
       grpc::StatusCode::INVALID_ARGUMENT, "scanner_origin_cam_m: x, y and z must be finite"},
      {"scanner origin far", [](auto& r) { r.mutable_scanner_origin_cam_m()->set_z(-40); },
       grpc::StatusCode::INVALID_ARGUMENT, "scanner_origin_cam_m: 40.0"},
      {"scanner top elevation not finite",
       [](auto& r) { r.set_scanner_top_elevation_deg(std::numeric_limits<double>::quiet_NaN()); },
       grpc::StatusCode::INVALID_ARGUMENT, "scanner_top_elevation_deg: nan degrees is not within -+60"},
      {"scanner top elevation past the zenith", [](auto& r) { r.set_scanner_top_elevation_deg(95); },
       grpc::StatusCode::INVALID_ARGUMENT, "scanner_top_elevation_deg: 95.00 degrees is not within -+60"},
      {"image bomb",
       [](auto& r) {
         // A PNG header claiming 100000 x 100000 pixels: refused before any decoding.
         const unsigned char png[] = {0x89, 'P', 'N',  'G',  '\r', '\n', 0x1a, '\n', 0,    0,
                                      0,    13,  'I',  'H',  'D',  'R',  0,    1,    0x86, 0xa0,
                                      0,    1,   0x86, 0xa0, 8,    2,    0,    0,    0};
         r.mutable_image()->set_encoded(png, sizeof png);
       },
       grpc::StatusCode::INVALID_ARGUMENT,
       "image.encoded (from its header): 100000x100000 pixels; this server accepts at most 4096x1280"},
      {"far point",
       [](auto& r) {
         const float far = 3e6f;
         std::memcpy(r.mutable_cloud()->mutable_data()->data() + 12 * 7, &far, 4);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "cloud.data: point 7 lies beyond 100 km"},
      {"engine needs a prior",
       [](auto& r) {
         r.clear_depth_prior();
         r.set_engine("geometric");
       },
       grpc::StatusCode::INVALID_ARGUMENT, "needs a depth prior"},
  };
  for (const auto& c : cases) {
    auto req = request("bad-" + c.name);
    c.mutate(req);
    v1::RegisterResponse resp;
    const auto st = h.call(req, &resp);
    EXPECT_EQ(st.error_code(), c.code) << c.name << ": " << st.error_message();
    EXPECT_THAT(st.error_message(), HasSubstr(c.message)) << c.name;
  }
  EXPECT_FALSE(h.engine->computed("bad-empty cloud"));
}

TEST(Service, StreamAnswersEveryFrameAndReportsBadOnesInline) {
  Harness h;
  grpc::ClientContext ctx;
  auto stream = h.stub->RegisterStream(&ctx);
  auto bad = request("s-bad", false);
  bad.mutable_cloud()->clear_data();
  ASSERT_TRUE(stream->Write(request("s-1", false)));
  ASSERT_TRUE(stream->Write(bad));
  ASSERT_TRUE(stream->Write(request("s-2", false)));
  ASSERT_TRUE(stream->WritesDone());
  std::map<std::string, v1::RegisterResponse> got;
  v1::RegisterResponse r;
  while (stream->Read(&r)) got[r.request_id()] = r;
  EXPECT_TRUE(stream->Finish().ok());
  ASSERT_EQ(got.size(), 3u);
  EXPECT_FALSE(got["s-1"].has_error());
  EXPECT_FALSE(got["s-2"].has_error());
  EXPECT_EQ(got["s-bad"].error().code(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_THAT(got["s-bad"].error().message(), HasSubstr("cloud.data"));
}

TEST(Service, StreamReadsNoFurtherThanItsBackpressureLimit) {
  service::ServerOptions o;
  o.max_batch = 1;  // a stream may then have max(4, 2 * 1) = 4 frames unanswered or unwritten
  Harness h(o);
  h.engine->hold();
  grpc::ClientContext ctx;
  auto stream = h.stub->RegisterStream(&ctx);
  std::thread writer([&] {
    for (int i = 0; i < 12; ++i)
      if (!stream->Write(request("p" + std::to_string(i), false))) break;
    stream->WritesDone();
  });
  ASSERT_TRUE(h.engine->wait_batches(1));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_LE(h.server->state().inflight_requests, 4);
  h.engine->release();
  int answered = 0;
  v1::RegisterResponse r;
  while (stream->Read(&r)) answered += !r.has_error();
  writer.join();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(answered, 12);
}

TEST(Service, ContentKeysAreReservedForTheServer) {
  Harness h;
  v1::PutDepthPriorRequest put;
  put.set_key("h:0123");
  api::encode_depth_prior(*sample().input.prior, put.mutable_prior());
  v1::PutDepthPriorResponse resp;
  grpc::ClientContext ctx;
  const auto st = h.stub->PutDepthPrior(&ctx, put, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("content hashes"));
  // Without a key the server names it by its content, and a request naming that key finds it.
  put.clear_key();
  grpc::ClientContext ctx2;
  ASSERT_TRUE(h.stub->PutDepthPrior(&ctx2, put, &resp).ok());
  EXPECT_THAT(resp.key(), ::testing::StartsWith("h:"));
  EXPECT_EQ(resp.key().size(), 34u);
  auto req = request("by-content-key", false);
  req.set_depth_key(resp.key());
  v1::RegisterResponse out;
  ASSERT_TRUE(h.call(req, &out).ok());
  EXPECT_TRUE(out.depth_from_cache());
}

TEST(Service, InfoReportsTheEffectiveSettings) {
  service::ServerOptions o;
  o.max_batch = 6;
  o.max_queue = 17;
  Harness h(o);
  grpc::ClientContext ctx;
  v1::ServerInfo info;
  ASSERT_TRUE(h.stub->GetServerInfo(&ctx, {}, &info).ok());
  EXPECT_EQ(info.default_engine(), "controlled");
  EXPECT_EQ(info.max_batch(), 6u);
  EXPECT_EQ(info.max_queue(), 17u);
  EXPECT_EQ(info.input_width(), 512u);
  EXPECT_EQ(info.num_points(), 40960u);
  EXPECT_THAT(std::vector<std::string>(info.engines().begin(), info.engines().end()),
              ::testing::Contains("geometric"));
}

TEST(Service, ExportsEveryMetricTheDashboardsUse) {
  Harness h;
  v1::RegisterResponse resp;
  ASSERT_TRUE(h.call(request("m0"), &resp).ok());
  const std::string text = h.metrics->text();
  for (const char* name : {"i2p_requests_total{",
                           "i2p_request_duration_seconds_bucket{",
                           "i2p_queue_duration_seconds_bucket{",
                           "i2p_stage_duration_seconds_bucket{",
                           "stage=\"decode\"",
                           "stage=\"prepare\"",
                           "stage=\"compute\"",
                           "stage=\"postprocess\"",
                           "i2p_batch_size_bucket{",
                           "i2p_queue_depth ",
                           "i2p_inflight_requests ",
                           "i2p_depth_cache_lookups_total{result=\"hit\"}",
                           "i2p_depth_cache_lookups_total{result=\"miss\"}",
                           "i2p_depth_cache_evictions_total ",
                           "i2p_depth_cache_bytes ",
                           "i2p_depth_cache_capacity_bytes ",
                           "process_resident_memory_bytes ",
                           "le=\"0.1\"",
                           "i2p_results_total{",
                           "i2p_prior_agreement_bucket{"})
    EXPECT_NE(text.find(name), std::string::npos) << name;
  EXPECT_EQ(metric_value(text, "i2p_requests_total{caller=\"anonymous\",code=\"OK\",method=\"Register\"}"),
            1);
  // The controlled engine is confident with an agreement of 0.75.
  EXPECT_EQ(metric_value(text, "i2p_results_total{confident=\"true\",engine=\"controlled\"}"), 1);
  EXPECT_EQ(metric_value(text, "i2p_results_total{confident=\"false\",engine=\"controlled\"}"),
            0);  // exists at 0
  EXPECT_DOUBLE_EQ(metric_value(text, "i2p_prior_agreement_sum{engine=\"controlled\"}"), 0.75);
  EXPECT_EQ(metric_value(text, "i2p_prior_agreement_bucket{engine=\"controlled\",le=\"0.7\"}"), 0);
  EXPECT_EQ(metric_value(text, "i2p_prior_agreement_bucket{engine=\"controlled\",le=\"0.75\"}"), 1);
  // The prior's pixel noise, from the result's diagnostics (0.018).
  EXPECT_DOUBLE_EQ(metric_value(text, "i2p_prior_pixel_noise_sum{engine=\"controlled\"}"), 0.018);
  EXPECT_EQ(metric_value(text, "i2p_prior_pixel_noise_bucket{engine=\"controlled\",le=\"0.0175\"}"), 0);
  EXPECT_EQ(metric_value(text, "i2p_prior_pixel_noise_bucket{engine=\"controlled\",le=\"0.021\"}"), 1);
}

TEST(Service, ShutdownDrainsQueuedAndRunningWork) {
  service::ServerOptions o;
  o.max_batch = 1;
  Harness h(o);
  h.engine->delay_ms_ = 150;
  std::vector<std::thread> callers;
  std::vector<grpc::Status> st(3);
  std::vector<v1::RegisterResponse> resp(3);
  for (int i = 0; i < 3; ++i)
    callers.emplace_back([&, i] { st[i] = h.call(request("z" + std::to_string(i), false), &resp[i]); });
  ASSERT_TRUE(h.engine->wait_batches(1));
  for (int k = 0; k < polls(100) && h.server->state().inflight_requests < 3; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  h.server->shutdown(scaled(std::chrono::seconds(10)));
  for (auto& t : callers) t.join();
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(st[i].ok()) << i << ": " << st[i].error_message();
  EXPECT_EQ(h.server->state().inflight_requests, 0);
  // After the drain the port is closed.
  v1::RegisterResponse late;
  EXPECT_FALSE(h.call(request("after", false), &late, std::chrono::milliseconds(500)).ok());
}

TEST(Service, ReflectionListsTheService) {
  // What grpcurl does first: ServerReflectionInfo with list_services (field 7, an empty string).
  Harness h;
  grpc::GenericStub generic(h.channel());
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(10)));
  auto call =
      generic.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  auto step = [&](auto&& op) {
    void* tag;
    bool ok = false;
    op();
    return cq.Next(&tag, &ok) && ok;
  };
  ASSERT_TRUE(step([&] { call->StartCall(reinterpret_cast<void*>(1)); }));
  const char list_services[] = {0x3a, 0x00};
  grpc::Slice slice(list_services, sizeof list_services);
  grpc::ByteBuffer request(&slice, 1);
  ASSERT_TRUE(step([&] { call->Write(request, reinterpret_cast<void*>(2)); }));
  ASSERT_TRUE(step([&] { call->WritesDone(reinterpret_cast<void*>(3)); }));
  grpc::ByteBuffer response;
  ASSERT_TRUE(step([&] { call->Read(&response, reinterpret_cast<void*>(4)); }));
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(response.Dump(&slices).ok());
  std::string bytes;
  for (const auto& sl : slices) bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
  EXPECT_NE(bytes.find("i2p.v1.Registration"), std::string::npos);
  EXPECT_NE(bytes.find("grpc.health.v1.Health"), std::string::npos);
  grpc::Status final_status;
  step([&] { call->Finish(&final_status, reinterpret_cast<void*>(5)); });
  cq.Shutdown();
  void* tag;
  bool ok;
  while (cq.Next(&tag, &ok)) {
  }
}

TEST(Service, HealthIsServingOnceStarted) {
  Harness h;
  auto stub = grpc::health::v1::Health::NewStub(h.channel());
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckRequest req;
  grpc::health::v1::HealthCheckResponse resp;
  ASSERT_TRUE(stub->Check(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST(Service, HealthIsNotServingUntilWarmedUp) {
  auto engine = std::make_shared<ControlledEngine>();
  engine->hold();  // the warm-up batch waits here
  service::ServerOptions o;
  const int port = free_port();
  o.listen = "127.0.0.1:" + std::to_string(port);
  o.default_engine = "controlled";
  o.max_batch = 1;
  std::unique_ptr<service::Server> server;
  std::thread starter([&] {
    auto s = service::Server::start(o, {{"controlled", engine}}, nullptr);
    if (s) server = std::move(*s);
  });
  ASSERT_TRUE(engine->wait_batches(1));  // warming up
  auto stub = grpc::health::v1::Health::NewStub(client::make_channel(o.listen, 4 << 20));
  auto check = [&] {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(5)));
    grpc::health::v1::HealthCheckResponse resp;
    const auto st = stub->Check(&ctx, {}, &resp);
    return st.ok() ? resp.status() : grpc::health::v1::HealthCheckResponse::UNKNOWN;
  };
  EXPECT_EQ(check(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  engine->release();
  starter.join();
  ASSERT_TRUE(server);
  EXPECT_EQ(check(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST(Service, RejectsCudaOnACpuBuild) {
  service::ServerOptions o;
  o.device = "cuda:0";
  const auto st = o.validate();
  ASSERT_FALSE(st.ok());
  EXPECT_THAT(st.error().message, HasSubstr("no CUDA"));
}

}  // namespace
