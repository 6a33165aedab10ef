// The service tests' shared parts: a controllable engine, one synthetic protocol sample, a server on a free
// loopback port with a stub, and readers of the Prometheus text.
#pragma once

#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <cstdlib>
#include <mutex>
#include <set>
#include <thread>

#include "i2p/api/convert.hpp"
#include "i2p/client/client.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/service/server.hpp"

namespace i2p_service_test {

using namespace i2p;
namespace v1 = ::i2p::v1;

// Sanitizer builds run several times slower: I2P_TEST_TIME_SCALE (tools/sanitize.sh sets it, >= 1) stretches
// the timeouts within which something must happen, never the short deadlines a test expects to expire.
inline double time_scale() {
  static const double scale = [] {
    const char* e = std::getenv("I2P_TEST_TIME_SCALE");
    const double v = e ? std::atof(e) : 1.0;
    return v >= 1 ? v : 1.0;
  }();
  return scale;
}
template <class Rep, class Period>
std::chrono::milliseconds scaled(std::chrono::duration<Rep, Period> d) {
  return std::chrono::milliseconds(
      static_cast<std::int64_t>(std::chrono::duration<double, std::milli>(d).count() * time_scale()));
}
// The number of polls of a loop that polls every few milliseconds, stretched alike.
inline int polls(int n) { return static_cast<int>(n * time_scale()); }

// An engine under the test's control: records what it computed, can hold a batch until released, returns
// the initial guess (or identity).
class ControlledEngine final : public engines::Engine {
 public:
  std::string name() const override { return "controlled"; }
  std::vector<engines::RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const> batch) const override {
    std::unique_lock lock(mutex_);
    for (const auto* in : batch) {
      computed_.insert(in->id);
      last_image_ = {in->image.width, in->image.height};
      last_points_ = in->cloud.size();
      last_camera_ = in->camera;
      last_scanner_ = in->scanner_origin_cam_m;
      last_scanner_top_ = in->scanner_top_elevation_deg;
      last_prior_ = {in->prior.width(), in->prior.height()};
    }
    ++batches_;
    entered_.notify_all();
    released_cv_.wait(lock, [&] { return !hold_; });
    lock.unlock();
    if (const int ms = delay_ms_.load(); ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    std::vector<engines::RegistrationResult> out(batch.size());
    for (size_t i = 0; i < batch.size(); ++i) {
      out[i].T_cam_cloud = batch[i]->T_cam_cloud_init.value_or(geometry::Pose{});
      out[i].fitness = 0.5;
      out[i].confident = true;
      out[i].agreement = 0.75;
      out[i].diagnostics = {{"other", 1.0}, {"prior_pixel_noise_log", 0.018}};
    }
    return out;
  }
  void hold() {
    std::lock_guard lock(mutex_);
    hold_ = true;
  }
  void release() {
    {
      std::lock_guard lock(mutex_);
      hold_ = false;
    }
    released_cv_.notify_all();
  }
  bool wait_batches(int n, std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
    std::unique_lock lock(mutex_);
    return entered_.wait_for(lock, scaled(timeout), [&] { return batches_ >= n; });
  }
  bool computed(const std::string& id) const {
    std::lock_guard lock(mutex_);
    return computed_.count(id) > 0;
  }
  // What the last batch's last input looked like (read under the engine's lock: the lanes write it).
  struct Seen {
    std::pair<int, int> image, prior;
    Eigen::Index points = 0;
    geometry::PinholeCamera camera;
    std::optional<Eigen::Vector3d> scanner;
    std::optional<double> scanner_top_deg;
  };
  Seen last() const {
    std::lock_guard lock(mutex_);
    return {last_image_, last_prior_, last_points_, last_camera_, last_scanner_, last_scanner_top_};
  }
  std::atomic<int> delay_ms_{0};  // set by the test while lanes may read it
  mutable std::mutex mutex_;
  mutable std::condition_variable entered_, released_cv_;
  mutable std::set<std::string> computed_;
  mutable int batches_ = 0;
  mutable std::pair<int, int> last_image_{0, 0}, last_prior_{0, 0};
  mutable Eigen::Index last_points_ = 0;
  mutable geometry::PinholeCamera last_camera_;
  mutable std::optional<Eigen::Vector3d> last_scanner_;
  mutable std::optional<double> last_scanner_top_;
  bool hold_ = false;
};

// One synthetic protocol sample, made once.
inline const data::Sample& sample() {
  static const data::Sample s = [] {
    eval::SyntheticSourceOptions o;
    o.count = 1;
    o.seed = 7;
    auto src = eval::make_synthetic_source(o);
    return *(*src)->sample(0);
  }();
  return s;
}

inline v1::RegisterRequest request(const std::string& id, bool with_prior = true) {
  auto r = api::make_request(sample().input, api::ImageEncoding::kRaw, with_prior);
  r.set_request_id(id);
  return r;
}

inline constexpr std::chrono::milliseconds kCallTimeout{30'000};

struct Harness {
  std::shared_ptr<ControlledEngine> engine = std::make_shared<ControlledEngine>();
  eval::GroundTruthTable truth;
  std::shared_ptr<service::Metrics> metrics = std::make_shared<service::Metrics>();
  std::unique_ptr<service::Server> server;
  std::unique_ptr<v1::Registration::Stub> stub;

  explicit Harness(service::ServerOptions o = {}) {
    o.listen = "127.0.0.1:0";
    o.warm_up = false;
    o.default_engine = "controlled";
    engines::EngineOptions eo;
    eo.ground_truth = truth.lookup();
    service::EngineMap engines{{"controlled", engine}};
    engines["oracle"] = std::shared_ptr<const engines::Engine>(engines::make_engine("oracle", eo).value());
    engines["geometric"] =
        std::shared_ptr<const engines::Engine>(engines::make_engine("geometric", {}).value());
    auto s = service::Server::start(o, engines, metrics);
    if (!s) throw std::runtime_error(s.error().message);
    server = std::move(*s);
    stub = v1::Registration::NewStub(channel());
  }
  std::shared_ptr<grpc::Channel> channel(int connection = 0) const {
    return client::make_channel("127.0.0.1:" + std::to_string(server->port()), 64 << 20, connection);
  }
  grpc::Status call(const v1::RegisterRequest& req, v1::RegisterResponse* resp,
                    std::chrono::milliseconds timeout = kCallTimeout) const {
    grpc::ClientContext ctx;
    // The default is a bound on a call that must succeed (scaled); a given timeout is taken as it is.
    ctx.set_deadline(std::chrono::system_clock::now() +
                     (timeout == kCallTimeout ? scaled(timeout) : timeout));
    return stub->Register(&ctx, req, resp);
  }
};

// Sum of a counter in Prometheus text, e.g. value("i2p_depth_cache_lookups_total{result=\"hit\"}").
inline double metric_value(const std::string& text, const std::string& series) {
  const auto pos = text.find("\n" + series + " ");
  if (pos == std::string::npos) return -1;
  return std::stod(text.substr(pos + series.size() + 2));
}

inline int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
  socklen_t len = sizeof addr;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  ::close(fd);
  return ntohs(addr.sin_port);
}

}  // namespace i2p_service_test
