// The registration service: gRPC callback handlers (never blocking) in front of a pipeline
//   admission (bounded queue) -> preparation workers (decode, validate, depth-prior cache, resize/crop,
//   voxelise/sample) -> dynamic batcher -> execution lanes (engine.register_batch) -> answer.
// Deadlines and cancellation are checked before decoding and again before a request joins a batch; a request
// that expired there is answered DEADLINE_EXCEEDED (or CANCELLED) and never computed. Every request gets
// exactly one answer. Health (grpc.health.v1) is NOT_SERVING until warm-up is done and again while draining.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/depth_prior.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/service/depth_cache.hpp"
#include "i2p/service/metrics.hpp"

namespace i2p::service {

struct ServerOptions {
  std::string listen = "0.0.0.0:50051";  // gRPC address; port 0 picks a free port (see Server::port)
  std::string default_engine = "geometric";
  std::string checkpoint;               // engines with weights
  std::string device = "cpu";           // "cpu" (this build has no CUDA lanes)
  int max_batch = 8;                    // requests per engine call (Triton: max_batch_size)
  std::int64_t max_queue_delay_us = 0;  // longest a request waits for its batch to fill (Triton's default 0)
  int max_queue = 128;                  // admitted, not yet batched; beyond -> UNAVAILABLE at once
  int lanes = 1;                        // execution lanes (CPU workers), each runs one batch at a time
  int prepare_workers = 2;              // threads that decode and prepare requests
  size_t depth_cache_bytes = 256ull << 20;  // byte budget of the depth-prior cache
  // Second tier shared by replicas ("redis://HOST:PORT[/DB]"; empty = in-process cache only): uploads are
  // written through, local misses of a key are looked up there before the depth folder.
  std::string depth_cache_remote;
  std::chrono::milliseconds remote_timeout{250};   // per Redis operation
  std::chrono::milliseconds remote_backoff{1000};  // after a failure, the store is skipped this long
  std::chrono::seconds remote_ttl{86400};          // entries expire (0 = never)
  std::filesystem::path depth_dir;  // <key>.npy + <key>.confidence.npy looked up on a cache miss
  data::ConfidenceKind depth_dir_kind = data::ConfidenceKind::kUniDepthUncertainty;
  size_t max_message_bytes = 64ull << 20;  // gRPC receive and send limit
  bool warm_up = true;                     // run each engine before reporting SERVING
  data::ProtocolSettings protocol;         // input size, points, voxel size the server prepares with
  std::string protocol_name = "kitti";     // the preset `protocol` came from (GetServerInfo reports it)
  // Security (docs/operations.md, "Security"). tls_cert + tls_key (PEM): the port serves TLS only;
  // tls_client_ca (PEM): clients must present a certificate it signed (mTLS). auth_tokens: a file of
  // `NAME TOKEN` lines; every i2p.v1.Registration call then needs `authorization: Bearer TOKEN`.
  std::filesystem::path tls_cert, tls_key, tls_client_ca, auth_tokens;
  // A plaintext port serving grpc.health.v1 Check alone (host:port; empty = none), for probes that cannot
  // speak TLS (Kubernetes' gRPC probes); it mirrors the main port's status and serves nothing else.
  std::string health_listen;
  int max_inflight_per_caller =
      0;  // requests of one caller in flight; beyond -> RESOURCE_EXHAUSTED (0 = off)
  // Refuse (UNAVAILABLE) at once a request whose deadline is shorter than the queue's predicted wait.
  bool admit_by_deadline = true;
  double drain_grace_s = 5;  // reported by GetServerInfo; the program waits it (begin_drain)

  Status validate() const;
};

using EngineMap = std::map<std::string, std::shared_ptr<const engines::Engine>>;

class Server {
 public:
  // Builds the pipeline, binds the port, warms up and reports SERVING. `engines` must hold default_engine.
  static Result<std::unique_ptr<Server>> start(const ServerOptions& options, EngineMap engines,
                                               std::shared_ptr<Metrics> metrics);
  ~Server();  // shuts down (drain timeout 0) if shutdown() was not called

  int port() const;         // the bound gRPC port
  int health_port() const;  // the bound probe port (0 without health_listen)
  const ServerOptions& options() const;
  DepthCacheStats cache_stats() const;
  StateSnapshot state() const;

  // The first step of a drain: health turns NOT_SERVING (load balancers stop sending) while calls are still
  // accepted and computed as usual; shutdown() follows after the grace period.
  void begin_drain();
  // Re-reads the token file (SIGHUP); on an error the old tokens stay in force.
  Status reload_tokens();

  // Graceful: health NOT_SERVING, stop accepting calls, finish queued and running requests; calls still
  // pending after drain_timeout are cancelled (answered CANCELLED). Returns once every call is answered and
  // the workers have stopped. Safe to call more than once.
  void shutdown(std::chrono::milliseconds drain_timeout);
  // Blocks until shutdown() has completed (from another thread).
  void wait();

  class Impl;

 private:
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The build's version string (project version + git description when known).
std::string build_version();

}  // namespace i2p::service
