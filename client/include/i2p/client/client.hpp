// The client side of i2p.v1: channels with raised message limits, the load generator behind
// `i2p-client bench`, and the overlay picture of `i2p-client register --overlay`.
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/v1/registration.grpc.pb.h"

namespace i2p::client {

namespace v1 = ::i2p::v1;

// How the client reaches a server: plaintext, or TLS (the server verified against ca_pem, or the system's
// roots when it is empty; a client certificate for mTLS), and a bearer token sent with every call.
struct Security {
  bool tls = false;
  std::string ca_pem, cert_pem, key_pem;  // PEM text
  std::string server_name;                // expected name in the server's certificate (default: the host)
  std::string token;                      // sent as `authorization: Bearer TOKEN`; empty = none
};

// The files and settings as the command line names them.
struct SecurityFiles {
  bool tls = false;  // TLS with the system's roots (implied by any of the files below)
  std::string ca, cert, key, server_name, token_file;
  bool token_from_env = true;  // I2P_TOKEN, when no token_file is given
};
Result<Security> load_security(const SecurityFiles& files);

// Adds the token's metadata to a call (nothing without a token).
void authorize(grpc::ClientContext& context, const Security& security);

// A channel to host:port (or any gRPC target, e.g. dns:///name:port) with send/receive limits of
// max_message_bytes and round-robin load balancing over every address the name resolves to. Channels with
// different `connection` numbers never share a TCP connection (a local subchannel pool each).
std::shared_ptr<grpc::Channel> make_channel(const std::string& address, size_t max_message_bytes,
                                            int connection = 0, const Security& security = {});

enum class Arrival { kConstant, kPoisson };

struct BenchOptions {
  std::vector<std::string> servers;  // host:port, calls spread round-robin over connections
  int concurrency = 1;               // callers, each with at most one call in flight
  int connections = 1;               // channels (TCP connections)
  double rps = 0;                    // 0 = closed loop (each caller sends as soon as its last call returned)
  Arrival arrival = Arrival::kConstant;
  double duration_s = 0;   // stop after this long (0 = use requests)
  long requests = 0;       // stop after this many measured calls (0 = use duration)
  long warmup = 0;         // calls made first and left out of every figure
  int timeout_ms = 10000;  // deadline of every call
  size_t max_message_bytes = 64ull << 20;
  std::uint64_t seed = 1;  // Poisson arrivals
  Security security;       // TLS and token of every channel and call
  bool stream = false;     // each caller sends its calls as frames of one RegisterStream
};

struct CallRecord {
  long index = 0;
  std::string request_id;
  double start_s = 0;     // since the measured phase began
  double latency_ms = 0;  // client-side, send to answer
  int code = 0;           // grpc::StatusCode
  std::string message;
  std::uint32_t batch_size = 0;
  bool depth_from_cache = false;
  v1::ServerTimings timings;
};

struct BenchReport {
  long requests = 0, ok = 0;
  std::map<std::string, long> errors;  // status code name -> count
  double duration_s = 0, throughput_rps = 0;
  // Over successful calls, milliseconds.
  double p50_ms = 0, p90_ms = 0, p95_ms = 0, p99_ms = 0, max_ms = 0, mean_ms = 0;
  // Means of the server-side timings of successful calls, milliseconds.
  double server_queue_ms = 0, server_decode_ms = 0, server_prepare_ms = 0, server_compute_ms = 0,
         server_postprocess_ms = 0, server_total_ms = 0;
  double mean_batch_size = 0, cache_hit_ratio = 0;
  std::string first_error;  // code and message of the first failure, if any
  BenchOptions options;
  std::vector<CallRecord> records;  // measured calls, in completion order
};

// Sends `requests` (cycled; each call gets a unique request_id "<id>#<n>") as options say. `progress` (may be
// empty) is called about twice a second with the calls finished so far.
Result<BenchReport> run_bench(const std::vector<v1::RegisterRequest>& requests, const BenchOptions& options,
                              const std::function<void(const BenchReport& so_far)>& progress);

std::string format_summary(const BenchReport& report);
std::string progress_line(const BenchReport& so_far);
std::string report_json(const BenchReport& report);
Status write_csv(const std::filesystem::path& path, const BenchReport& report);

// The cloud projected into the image with T_cam_cloud, points coloured by depth (near red .. far blue) over
// the dimmed image; with a ground truth, the estimate's panel above the ground truth's.
data::ImageRgb8 overlay(const data::ImageRgb8& image, const geometry::PinholeCamera& camera,
                        const data::PointCloud& cloud, const geometry::Pose& T_cam_cloud,
                        const std::optional<geometry::Pose>& T_cam_cloud_gt);

}  // namespace i2p::client
