// The service against a hostile network: inputs built to crash, exhaust or confuse it (each refused with a
// bounded message naming the field, the server still answering afterwards), degenerate inputs refused with
// their reason, bearer tokens, the per-caller bound, TLS and mTLS, and the drain's grace period.
#include <gmock/gmock.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <optional>

#include "grpc/health/v1/health.grpc.pb.h"
#include "i2p/api/limits.hpp"
#include "i2p/data/npy.hpp"
#include "i2p/service/auth.hpp"
#include "service_harness.hpp"

namespace {

using namespace i2p;
using namespace i2p_service_test;
namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A .npy file (format 2.0: a 4-byte header length) with a free-form header dict and `data_bytes` of data.
std::string npy_v2(const std::string& dict, size_t data_bytes) {
  std::string b = "\x93NUMPY";
  b += static_cast<char>(2);
  b += static_cast<char>(0);
  const auto n = static_cast<std::uint32_t>(dict.size());
  for (int i = 0; i < 4; ++i) b += static_cast<char>((n >> (8 * i)) & 0xff);
  return b + dict + std::string(data_bytes, '\0');
}

// A PNG of only a signature and an IHDR chunk claiming width x height.
std::string png_header(std::uint32_t w, std::uint32_t h) {
  std::string b = "\x89PNG\r\n\x1a\n";
  b += std::string("\0\0\0\x0dIHDR", 8);
  for (std::uint32_t v : {w, h})
    for (int i = 3; i >= 0; --i) b += static_cast<char>((v >> (8 * i)) & 0xff);
  b += std::string("\x08\x02\0\0\0", 5);
  return b;
}

grpc::Status put(const Harness& h, const v1::PutDepthPriorRequest& req, const std::string& token = "") {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(30)));
  if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
  v1::PutDepthPriorResponse resp;
  return h.stub->PutDepthPrior(&ctx, req, &resp);
}

struct Hostile {
  std::string name;
  std::function<void(v1::RegisterRequest&)> mutate;
  grpc::StatusCode code;
  std::string message;
};

std::string packed_points(const std::vector<Eigen::Vector3f>& points) {
  std::string d(points.size() * 12, '\0');
  for (size_t i = 0; i < points.size(); ++i) std::memcpy(d.data() + 12 * i, points[i].data(), 12);
  return d;
}

// Finding 1-3 and 5 of the network review: each used to crash the server, exhaust it, or be answered with a
// meaningless pose. Now each is refused with a message naming the field and shorter than the limits allow.
TEST(ServiceSecurity, HostileRequestsAreRefusedAndTheServerStaysUp) {
  Harness h;
  const std::string big_descr = npy_v2(
      "{'descr': '" + std::string(30000, 'f') + "', 'fortran_order': False, 'shape': (160, 512), }", 0);
  const std::string big_shape =
      npy_v2("{'descr': '<f4', 'fortran_order': False, 'shape': (" + std::string(60000, '1') + "), }", 0);
  const std::string negative =
      npy_v2("{'descr': '<f4', 'fortran_order': False, 'shape': (-160, 512), }", 160 * 512 * 4);
  const std::vector<Hostile> cases = {
      {"npy descr 30 kB", [&](auto& r) { r.mutable_depth_prior()->mutable_depth_m()->set_npy(big_descr); },
       grpc::StatusCode::INVALID_ARGUMENT, "depth_prior.depth_m.npy: .npy header of 30"},
      {"npy shape 60 kB", [&](auto& r) { r.mutable_depth_prior()->mutable_depth_m()->set_npy(big_shape); },
       grpc::StatusCode::INVALID_ARGUMENT, "(at most 10000)"},
      {"npy negative shape",
       [&](auto& r) { r.mutable_depth_prior()->mutable_confidence()->set_npy(negative); },
       grpc::StatusCode::INVALID_ARGUMENT,
       "depth_prior.confidence.npy: .npy header 'shape' has a negative dimension"},
      {"engine 9 kB", [](auto& r) { r.set_engine(std::string(9000, 'e')); },
       grpc::StatusCode::INVALID_ARGUMENT, "engine: 9000 characters, at most 64"},
      {"engine 100 kB", [](auto& r) { r.set_engine(std::string(100000, 'e')); },
       grpc::StatusCode::INVALID_ARGUMENT, "engine: 100000 characters"},
      {"engine not printable", [](auto& r) { r.set_engine(std::string("a\nb\x01", 4)); },
       grpc::StatusCode::NOT_FOUND, "engine 'a?b?': unknown"},
      {"request_id 1 MiB", [](auto& r) { r.set_request_id(std::string(1 << 20, 'r')); },
       grpc::StatusCode::INVALID_ARGUMENT, "request_id: 1048576 characters, at most 128"},
      {"depth key 100 kB", [](auto& r) { r.set_depth_key(std::string(100000, 'k')); },
       grpc::StatusCode::INVALID_ARGUMENT, "depth_key: 100000 characters, at most 200"},
      {"png 8000x8000", [](auto& r) { r.mutable_image()->set_encoded(png_header(8000, 8000)); },
       grpc::StatusCode::INVALID_ARGUMENT,
       "image.encoded (from its header): 8000x8000 pixels; this server accepts at most"},
      {"png too small", [](auto& r) { r.mutable_image()->set_encoded(png_header(300, 100)); },
       grpc::StatusCode::INVALID_ARGUMENT, "is smaller than the server's 512x160 input"},
      {"raw 8000x8000",
       [](auto& r) {
         r.mutable_image()->mutable_raw()->set_width(8000);
         r.mutable_image()->mutable_raw()->set_height(8000);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "image.raw: 8000x8000 pixels"},
      {"one point",
       [](auto& r) {
         r.mutable_cloud()->set_data(packed_points({{1, 2, 3}}));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "cloud.data: 1 points; at least 100"},
      {"five points",
       [](auto& r) {
         r.mutable_cloud()->set_data(packed_points({{1, 2, 3}, {4, 5, 6}, {7, 8, 9}, {1, 1, 1}, {2, 2, 2}}));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "cloud.data: 5 points"},
      {"40960 identical points",
       [](auto& r) {
         r.mutable_cloud()->set_data(packed_points(std::vector<Eigen::Vector3f>(40960, {3, 1, 12})));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "the 40960 points span 0.000000 m at most"},
      {"two spots, 50000 points",
       [](auto& r) {
         std::vector<Eigen::Vector3f> p(50000, {3, 1, 12});
         for (size_t i = 0; i < p.size(); i += 2) p[i] = {-3, 1, 20};
         r.mutable_cloud()->set_data(packed_points(p));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "the 50000 points occupy 2 voxels"},
      {"depth 1e30 everywhere",
       [](auto& r) {
         auto* d = r.mutable_depth_prior()->mutable_depth_m()->mutable_raw()->mutable_data();
         const float far = 1e30f;
         for (size_t i = 0; i < d->size(); i += 4) std::memcpy(d->data() + i, &far, 4);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "depth_prior.depth: 0 of 81920 pixels hold a usable depth"},
      {"one depth everywhere",
       [](auto& r) {
         auto* d = r.mutable_depth_prior()->mutable_depth_m()->mutable_raw()->mutable_data();
         const float ten = 10.f;
         for (size_t i = 0; i < d->size(); i += 4) std::memcpy(d->data() + i, &ten, 4);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "every usable pixel holds the same depth"},
  };
  const auto limits = api::request_limits(data::ProtocolSettings{});
  for (const auto& c : cases) {
    auto req = request("hostile");
    c.mutate(req);
    v1::RegisterResponse resp;
    const auto st = h.call(req, &resp);
    EXPECT_EQ(st.error_code(), c.code) << c.name << ": " << st.error_message().substr(0, 300);
    EXPECT_THAT(st.error_message(), HasSubstr(c.message)) << c.name;
    EXPECT_LT(st.error_message().size(), 2 * limits.max_echo_chars + 200) << c.name;
  }
  // The same maps through PutDepthPrior.
  for (const std::string* npy : {&big_descr, &big_shape, &negative}) {
    v1::PutDepthPriorRequest p;
    p.set_key("hostile");
    api::encode_depth_prior(*sample().input.prior, p.mutable_prior());
    p.mutable_prior()->mutable_depth_m()->set_npy(*npy);
    const auto st = put(h, p);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message().substr(0, 300);
    EXPECT_THAT(st.error_message(), HasSubstr("prior.depth_m.npy: .npy header"));
  }
  v1::PutDepthPriorRequest long_key;
  long_key.set_key(std::string(5000, 'k'));
  api::encode_depth_prior(*sample().input.prior, long_key.mutable_prior());
  EXPECT_THAT(put(h, long_key).error_message(), HasSubstr("key: 5000 characters, at most 200"));
  // Still serving, and nothing hostile reached the engine.
  v1::RegisterResponse resp;
  ASSERT_TRUE(h.call(request("after-hostile"), &resp).ok());
  EXPECT_FALSE(h.engine->computed("hostile"));
}

// Finding 6: bytes that are no RegisterRequest at all. gRPC 1.51's callback API answers a message it cannot
// parse with UNIMPLEMENTED and an empty message before any handler runs (server_callback_handlers.h), so the
// service cannot say INVALID_ARGUMENT there; docs/service.md says what a client sees. The server goes on.
TEST(ServiceSecurity, UnparseableBytesAreRefusedByGrpcAndTheServerGoesOn) {
  Harness h;
  grpc::GenericStub generic(h.channel());
  for (const std::string& bytes :
       {std::string("\xff\xff\xff\xff"), std::string("\x0a\xff\xff\xff\xff\x0f", 6)}) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(10)));
    grpc::Slice slice(bytes.data(), bytes.size());
    const grpc::ByteBuffer request(&slice, 1);
    grpc::ByteBuffer response;
    std::mutex m;
    std::condition_variable cv;
    std::optional<grpc::Status> status;
    generic.UnaryCall(&ctx, "/i2p.v1.Registration/Register", {}, &request, &response, [&](grpc::Status st) {
      std::lock_guard lock(m);
      status = st;
      cv.notify_all();
    });
    std::unique_lock lock(m);
    ASSERT_TRUE(cv.wait_for(lock, scaled(std::chrono::seconds(10)), [&] { return status.has_value(); }));
    EXPECT_EQ(status->error_code(), grpc::StatusCode::UNIMPLEMENTED) << status->error_message();
  }
  v1::RegisterResponse resp;
  EXPECT_TRUE(h.call(request("after-garbage"), &resp).ok());
}

TEST(ServiceSecurity, InfoReportsTheLimits) {
  Harness h;
  grpc::ClientContext ctx;
  v1::ServerInfo info;
  ASSERT_TRUE(h.stub->GetServerInfo(&ctx, {}, &info).ok());
  EXPECT_EQ(info.limits().max_request_id_chars(), 128u);
  EXPECT_EQ(info.limits().max_engine_name_chars(), 64u);
  EXPECT_EQ(info.limits().max_npy_header_bytes(), data::kMaxNpyHeaderBytes);
  EXPECT_EQ(info.limits().max_image_width(), 4096u);  // 4x the 1024 px a 512 px crop at scale 0.5 needs
  EXPECT_EQ(info.limits().max_image_height(), 1280u);
  EXPECT_EQ(info.limits().min_image_width(), 1023u);  // 1023 * 0.5 rounds to 512
  EXPECT_EQ(info.limits().min_image_height(), 319u);
  EXPECT_DOUBLE_EQ(info.limits().max_prior_depth_m(), data::kMaxPriorDepthM);
  EXPECT_DOUBLE_EQ(info.limits().max_scanner_offset_m(), api::RequestLimits{}.max_scanner_offset_m);
  EXPECT_DOUBLE_EQ(info.limits().max_scanner_elevation_deg(), api::RequestLimits{}.max_scanner_elevation_deg);
  EXPECT_FALSE(info.security().tls());
  EXPECT_FALSE(info.security().tokens());
  EXPECT_DOUBLE_EQ(info.drain_grace_s(), 5.0);
}

// The KITTI full-resolution image (1242x375) and the protocol's input (512x160) are both accepted; one pixel
// short of what the resize needs is not.
TEST(ServiceSecurity, ImageSizeLimitsFollowTheProtocol) {
  const data::ProtocolSettings kitti;
  const auto l = api::request_limits(kitti);
  EXPECT_TRUE(api::check_image_size(1242, 375, kitti, l, "image").ok());
  EXPECT_TRUE(api::check_image_size(512, 160, kitti, l, "image").ok());
  EXPECT_TRUE(api::check_image_size(1023, 319, kitti, l, "image").ok());
  EXPECT_FALSE(api::check_image_size(1022, 375, kitti, l, "image").ok());
  EXPECT_FALSE(api::check_image_size(4097, 375, kitti, l, "image").ok());
  EXPECT_FALSE(api::check_image_size(1242, -375, kitti, l, "image").ok());
  // nuScenes (1600x900 at 0.2 to a 320x160 crop): its own bounds.
  const auto nu = data::ProtocolSettings::nuscenes();
  EXPECT_TRUE(api::check_image_size(1600, 900, nu, api::request_limits(nu), "image").ok());
}

// A token file in a temporary folder, rewritten by the tests.
struct TokenFile {
  fs::path path = fs::temp_directory_path() / ("i2p_tokens_" + std::to_string(::getpid()));
  explicit TokenFile(const std::string& text) { write(text); }
  ~TokenFile() { fs::remove(path); }
  void write(const std::string& text) const { std::ofstream(path) << text; }
};

grpc::Status info_call(const Harness& h, const std::string& authorization) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(10)));
  if (!authorization.empty()) ctx.AddMetadata("authorization", authorization);
  v1::ServerInfo info;
  return h.stub->GetServerInfo(&ctx, {}, &info);
}

TEST(ServiceSecurity, TokensAreRequiredNamedInMetricsAndReloaded) {
  const std::string alice = "alice-0123456789abcdef", bob = "bob-0123456789abcdef00";
  TokenFile file("# fleet callers\nalice " + alice + "\n\nbob " + bob + "  # the second\n");
  service::ServerOptions o;
  o.auth_tokens = file.path;
  Harness h(o);
  auto call_as = [&](const std::string& authorization, const std::string& id) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(30)));
    if (!authorization.empty()) ctx.AddMetadata("authorization", authorization);
    v1::RegisterResponse resp;
    return h.stub->Register(&ctx, request(id), &resp);
  };
  const auto none = call_as("", "no-token");
  EXPECT_EQ(none.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(none.error_message(), HasSubstr("authorization: Bearer TOKEN"));
  EXPECT_EQ(call_as("Bearer " + alice + "x", "bad-token").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(call_as("Basic " + alice, "bad-scheme").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(call_as("Bearer " + std::string(4000, 'x'), "long-token").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(call_as("Bearer " + alice, "alice-1").ok());
  EXPECT_TRUE(call_as("bearer " + bob, "bob-1").ok());
  EXPECT_FALSE(h.engine->computed("no-token"));
  EXPECT_EQ(info_call(h, "").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(info_call(h, "Bearer " + alice).ok());
  // Uploads and streams need the token too.
  v1::PutDepthPriorRequest p;
  p.set_key("k1");
  api::encode_depth_prior(*sample().input.prior, p.mutable_prior());
  EXPECT_EQ(put(h, p).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(put(h, p, bob).ok());
  {
    grpc::ClientContext ctx;
    auto stream = h.stub->RegisterStream(&ctx);
    stream->Write(request("stream-frame"));
    stream->WritesDone();
    v1::RegisterResponse r;
    EXPECT_FALSE(stream->Read(&r));
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  // Health stays open for probes.
  auto health = grpc::health::v1::Health::NewStub(h.channel());
  grpc::ClientContext hctx;
  grpc::health::v1::HealthCheckResponse hresp;
  ASSERT_TRUE(health->Check(&hctx, {}, &hresp).ok());
  EXPECT_EQ(hresp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  // The caller's name labels the requests; tokens never appear.
  const std::string text = h.metrics->text();
  EXPECT_EQ(metric_value(text, "i2p_requests_total{caller=\"alice\",code=\"OK\",method=\"Register\"}"), 1);
  EXPECT_EQ(metric_value(text, "i2p_requests_total{caller=\"bob\",code=\"OK\",method=\"Register\"}"), 1);
  EXPECT_EQ(
      metric_value(
          text,
          "i2p_requests_total{caller=\"unauthenticated\",code=\"UNAUTHENTICATED\",method=\"Register\"}"),
      4);
  EXPECT_EQ(text.find(alice), std::string::npos);
  // Reload: alice's token is revoked, carol's added; a broken file keeps what was in force.
  const std::string carol = "carol-0123456789abcdef";
  file.write("bob " + bob + "\ncarol " + carol + "\n");
  ASSERT_TRUE(h.server->reload_tokens().ok());
  EXPECT_EQ(call_as("Bearer " + alice, "alice-2").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(call_as("Bearer " + carol, "carol-1").ok());
  file.write("carol short\n");
  const auto bad = h.server->reload_tokens();
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.error().message, HasSubstr(":1: a token is 16-512 printable characters"));
  EXPECT_TRUE(call_as("Bearer " + carol, "carol-2").ok());
}

TEST(ServiceSecurity, TokenFilesAreCheckedLineByLine) {
  using service::TokenTable;
  EXPECT_THAT(TokenTable::parse("alice\n", "f").error().message, HasSubstr("f:1: expected `NAME TOKEN`"));
  EXPECT_THAT(TokenTable::parse("a 0123456789abcdef x\n", "f").error().message, HasSubstr("two fields"));
  EXPECT_THAT(TokenTable::parse("a/b 0123456789abcdef\n", "f").error().message, HasSubstr("a name is"));
  EXPECT_THAT(TokenTable::parse("anonymous 0123456789abcdef\n", "f").error().message, HasSubstr("a name is"));
  EXPECT_THAT(TokenTable::parse("a 0123456789abcdef\na 0123456789abcdeg\n", "f").error().message,
              HasSubstr("f:2: the name a appears twice"));
  EXPECT_THAT(TokenTable::parse("a 0123456789abcdef\nb 0123456789abcdef\n", "f").error().message,
              HasSubstr("already another name's"));
  EXPECT_THAT(TokenTable::parse("# nothing\n", "f").error().message, HasSubstr("no `NAME TOKEN` line"));
  const auto t = TokenTable::parse("a 0123456789abcdef\nb fedcba9876543210\n", "f");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->lookup("fedcba9876543210"), "b");
  EXPECT_EQ(t->lookup("0123456789abcdef"), "a");
  EXPECT_EQ(t->lookup("0123456789abcde"), std::nullopt);
  EXPECT_EQ(t->lookup(""), std::nullopt);
  EXPECT_EQ(service::bearer_token("Bearer  abc"), "abc");
  EXPECT_EQ(service::bearer_token("Bearer "), std::nullopt);
  EXPECT_EQ(service::bearer_token("Token abc"), std::nullopt);
}

TEST(ServiceSecurity, PerCallerInflightBound) {
  TokenFile file("alice alice-0123456789abcdef\nbob bob-0123456789abcdef00\n");
  service::ServerOptions o;
  o.auth_tokens = file.path;
  o.max_inflight_per_caller = 1;
  o.max_batch = 1;
  Harness h(o);
  h.engine->hold();
  auto call_as = [&](const std::string& token, const std::string& id) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(30)));
    ctx.AddMetadata("authorization", "Bearer " + token);
    v1::RegisterResponse resp;
    return h.stub->Register(&ctx, request(id), &resp);
  };
  grpc::Status first;
  std::thread t([&] { first = call_as("alice-0123456789abcdef", "a1"); });
  ASSERT_TRUE(h.engine->wait_batches(1));
  const auto second = call_as("alice-0123456789abcdef", "a2");
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(second.error_message(), HasSubstr("caller alice has 1 requests in flight"));
  grpc::Status other;
  std::thread u(
      [&] { other = call_as("bob-0123456789abcdef00", "b1"); });  // another caller is not bound by alice
  h.engine->release();
  t.join();
  u.join();
  EXPECT_TRUE(first.ok()) << first.error_message();
  EXPECT_TRUE(other.ok()) << other.error_message();
  EXPECT_TRUE(call_as("alice-0123456789abcdef", "a3").ok());  // released after the answer
}

// The certificate folders made in this run, removed when the test binary exits (they hold private keys).
struct CertFolders {
  std::map<std::string, fs::path> made;
  std::mutex mutex;
  ~CertFolders() {
    std::error_code ignored;
    for (const auto& [name, d] : made) fs::remove_all(d, ignored);
  }
};

// Development certificates made by tools/dev-certs.sh, once per test run: `name` is a folder of its own
// (each a separate CA).
fs::path certs(const std::string& name = "main") {
  static CertFolders folders;
  std::lock_guard lock(folders.mutex);
  auto& d = folders.made[name];
  if (d.empty()) {
    d = fs::temp_directory_path() / ("i2p_certs_" + std::to_string(::getpid()) + "_" + name);
    const std::string cmd = "bash " I2P_SOURCE_DIR "/tools/dev-certs.sh " + d.string() + " >/dev/null";
    if (std::system(cmd.c_str()) != 0) throw std::runtime_error("tools/dev-certs.sh failed");
  }
  return d;
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

grpc::Status info_over(const std::shared_ptr<grpc::Channel>& channel) {
  auto stub = v1::Registration::NewStub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(5)));
  v1::ServerInfo info;
  return stub->GetServerInfo(&ctx, {}, &info);
}

TEST(ServiceSecurity, TlsAndMutualTls) {
  service::ServerOptions o;
  o.tls_cert = certs() / "server.pem";
  o.tls_key = certs() / "server.key";
  Harness h(o);
  const std::string addr = "127.0.0.1:" + std::to_string(h.server->port());
  client::Security tls;
  tls.tls = true;
  tls.ca_pem = slurp(certs() / "ca.pem");
  EXPECT_TRUE(info_over(client::make_channel(addr, 4 << 20, 0, tls)).ok());
  EXPECT_TRUE(
      info_over(client::make_channel("localhost:" + std::to_string(h.server->port()), 4 << 20, 1, tls)).ok());
  EXPECT_FALSE(info_over(client::make_channel(addr, 4 << 20, 2)).ok());  // plaintext: refused
  client::Security wrong_name = tls;
  wrong_name.server_name = "elsewhere.example";
  EXPECT_FALSE(info_over(client::make_channel(addr, 4 << 20, 3, wrong_name)).ok());
  client::Security no_ca;  // the system's roots do not know the development CA
  no_ca.tls = true;
  EXPECT_FALSE(info_over(client::make_channel(addr, 4 << 20, 4, no_ca)).ok());

  service::ServerOptions m = o;
  m.tls_client_ca = certs() / "ca.pem";
  Harness mh(m);
  const std::string maddr = "127.0.0.1:" + std::to_string(mh.server->port());
  EXPECT_FALSE(info_over(client::make_channel(maddr, 4 << 20, 0, tls)).ok());  // no client certificate
  client::Security mtls = tls;
  mtls.cert_pem = slurp(certs() / "client.pem");
  mtls.key_pem = slurp(certs() / "client.key");
  EXPECT_TRUE(info_over(client::make_channel(maddr, 4 << 20, 1, mtls)).ok());
  client::Security stranger = tls;  // a client certificate of another CA
  stranger.cert_pem = slurp(certs("other") / "client.pem");
  stranger.key_pem = slurp(certs("other") / "client.key");
  EXPECT_FALSE(info_over(client::make_channel(maddr, 4 << 20, 2, stranger)).ok());
}

// Kubernetes' gRPC probes speak plaintext only: the probe port answers health, and nothing else.
TEST(ServiceSecurity, PlaintextProbePortBesideTls) {
  service::ServerOptions o;
  o.tls_cert = certs() / "server.pem";
  o.tls_key = certs() / "server.key";
  o.health_listen = "127.0.0.1:0";
  Harness h(o);
  ASSERT_GT(h.server->health_port(), 0);
  const auto probe = client::make_channel("127.0.0.1:" + std::to_string(h.server->health_port()), 4 << 20);
  auto check = [&](const std::string& service) {
    auto stub = grpc::health::v1::Health::NewStub(probe);
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + scaled(std::chrono::seconds(5)));
    grpc::health::v1::HealthCheckRequest req;
    req.set_service(service);
    grpc::health::v1::HealthCheckResponse resp;
    const auto st = stub->Check(&ctx, req, &resp);
    return st.ok() ? grpc::health::v1::HealthCheckResponse::ServingStatus_Name(resp.status())
                   : api::status_code_name(st.error_code());
  };
  EXPECT_EQ(check(""), "SERVING");
  EXPECT_EQ(check("i2p.v1.Registration"), "SERVING");
  EXPECT_EQ(check("other"), "NOT_FOUND");
  EXPECT_EQ(info_over(probe).error_code(), grpc::StatusCode::UNIMPLEMENTED);  // the API is not on this port
  h.server->begin_drain();
  EXPECT_EQ(check(""), "NOT_SERVING");
}

TEST(ServiceSecurity, TlsSettingsAreChecked) {
  service::ServerOptions o;
  o.tls_cert = certs() / "server.pem";
  EXPECT_THAT(o.validate().error().message, HasSubstr("--tls-cert and --tls-key go together"));
  o.tls_cert.clear();
  o.tls_client_ca = certs() / "ca.pem";
  EXPECT_THAT(o.validate().error().message, HasSubstr("--tls-client-ca needs --tls-cert"));
  o.tls_client_ca.clear();
  o.tls_cert = certs() / "missing.pem";
  o.tls_key = certs() / "server.key";
  o.listen = "127.0.0.1:0";
  o.default_engine = "identity";
  o.warm_up = false;
  auto s = service::Server::start(o, {{"identity", engines::make_engine("identity", {}).value()}}, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message, HasSubstr("--tls-cert"));
  o.tls_cert = certs() / "server.pem";  // a certificate with another CA's key: gRPC cannot listen with them
  o.tls_key = certs("other") / "server.key";
  s = service::Server::start(o, {{"identity", engines::make_engine("identity", {}).value()}}, nullptr);
  EXPECT_FALSE(s.ok());
}

// Finding 4: during the grace period health says NOT_SERVING while calls are still answered.
TEST(ServiceSecurity, DrainGraceKeepsServingWhileHealthSaysNotServing) {
  Harness h;
  h.server->begin_drain();
  auto health = grpc::health::v1::Health::NewStub(h.channel());
  grpc::ClientContext hctx;
  grpc::health::v1::HealthCheckResponse hresp;
  ASSERT_TRUE(health->Check(&hctx, {}, &hresp).ok());
  EXPECT_EQ(hresp.status(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  v1::RegisterResponse resp;
  EXPECT_TRUE(h.call(request("during-grace"), &resp).ok());
  h.server->shutdown(scaled(std::chrono::seconds(5)));
  EXPECT_FALSE(h.call(request("after-drain"), &resp, std::chrono::milliseconds(500)).ok());
}

}  // namespace
