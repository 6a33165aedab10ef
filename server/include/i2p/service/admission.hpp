// Admission: the bounded queue, the per-caller bound of requests in flight and admission by deadline, for
// Register, RegisterStream and PutDepthPrior alike. No gRPC types: refusals are Errors (kUnavailable,
// kResourceExhausted) the front end maps to status codes.
//
// Admission by deadline: a request whose remaining deadline is shorter than the wait the queue predicts for
// it is refused at once (UNAVAILABLE: another replica may be less loaded) instead of waiting to expire.
// The prediction is the requests ahead of it times the per-request compute time (an exponentially weighted
// mean over the batches run, seconds of batch compute divided by batch size), shared by the lanes; its own
// compute is not counted, so a request with nothing ahead is always admitted. No gRPC types: the server feeds
// it batch timings and asks before queueing.
#pragma once

#include <atomic>
#include <cstddef>
#include <map>
#include <mutex>
#include <optional>
#include <string>

#include "i2p/common/result.hpp"

namespace i2p::service {

class WaitEstimator {
 public:
  // weight: of the newest batch in the mean (0..1].
  explicit WaitEstimator(double weight = 0.2) : weight_(weight) {}

  // One batch of `size` requests took `seconds` of compute.
  void observe(double seconds, std::size_t size);
  // Seconds per request, once a batch has been observed.
  std::optional<double> per_request_s() const;
  // Predicted seconds a request waits behind `ahead` queued requests on `lanes` lanes; nothing before the
  // first observation.
  std::optional<double> predicted_s(std::size_t ahead, int lanes) const;

 private:
  double weight_;
  mutable std::mutex mutex_;
  std::optional<double> per_request_s_;
};

// kUnavailable with the numbers when `left_s` (seconds left of the request's deadline) is shorter than the
// predicted wait behind `ahead` requests; nothing with nothing ahead or before the first observation.
Status admit_by_deadline(const WaitEstimator& wait, std::size_t ahead, int lanes, double left_s);

// Requests admitted and not yet started (Triton's max_queue_size): beyond `capacity`, kUnavailable at once.
class QueueGate {
 public:
  explicit QueueGate(int capacity) : capacity_(capacity) {}
  Status enter();
  void leave() { --depth_; }
  int depth() const { return depth_.load(); }

 private:
  const int capacity_;
  std::atomic<int> depth_{0};
};

// Requests in flight per caller (`limit` > 0; 0 = no bound): beyond it, kResourceExhausted. The names come
// from the token file, so the map stays bounded.
class CallerGate {
 public:
  explicit CallerGate(int limit) : limit_(limit) {}
  bool enabled() const { return limit_ > 0; }
  Status acquire(const std::string& caller);
  void release(const std::string& caller);

 private:
  const int limit_;
  std::mutex mutex_;
  std::map<std::string, int> inflight_;
};

}  // namespace i2p::service
