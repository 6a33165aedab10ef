// Admission by deadline: a request whose remaining deadline is shorter than the wait the queue predicts for
// it is refused at once (UNAVAILABLE: another replica may be less loaded) instead of waiting to expire.
// The prediction is the requests ahead of it times the per-request compute time (an exponentially weighted
// mean over the batches run, seconds of batch compute divided by batch size), shared by the lanes; its own
// compute is not counted, so a request with nothing ahead is always admitted. No gRPC types: the server feeds
// it batch timings and asks before queueing.
#pragma once

#include <cstddef>
#include <mutex>
#include <optional>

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

}  // namespace i2p::service
