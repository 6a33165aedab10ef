#include "i2p/service/admission.hpp"

#include <algorithm>
#include <cstdio>

namespace i2p::service {

void WaitEstimator::observe(double seconds, std::size_t size) {
  if (size == 0 || !(seconds >= 0)) return;
  const double x = seconds / static_cast<double>(size);
  std::lock_guard lock(mutex_);
  per_request_s_ = per_request_s_ ? (1 - weight_) * *per_request_s_ + weight_ * x : x;
}

std::optional<double> WaitEstimator::per_request_s() const {
  std::lock_guard lock(mutex_);
  return per_request_s_;
}

std::optional<double> WaitEstimator::predicted_s(std::size_t ahead, int lanes) const {
  const auto t = per_request_s();
  if (!t) return std::nullopt;
  return *t * static_cast<double>(ahead) / std::max(1, lanes);
}

Status admit_by_deadline(const WaitEstimator& wait, std::size_t ahead, int lanes, double left_s) {
  if (ahead == 0) return {};
  const auto wait_s = wait.predicted_s(ahead, lanes);
  if (!wait_s || left_s >= *wait_s) return {};
  char text[200];
  std::snprintf(
      text, sizeof text,
      "the queue predicts %.0f ms (%zu requests ahead at %.1f ms each on %d lanes), more than the %.0f "
      "ms left of the deadline",
      *wait_s * 1e3, ahead, *wait.per_request_s() * 1e3, lanes, std::max(0.0, left_s) * 1e3);
  return Error{ErrorCode::kUnavailable, text};
}

Status QueueGate::enter() {
  if (depth_.fetch_add(1) >= capacity_) {
    --depth_;
    return Error{ErrorCode::kUnavailable,
                 "queue full: " + std::to_string(capacity_) + " requests are waiting (server --max-queue)"};
  }
  return {};
}

Status CallerGate::acquire(const std::string& caller) {
  if (limit_ <= 0) return {};
  std::lock_guard lock(mutex_);
  int& n = inflight_[caller];
  if (n >= limit_)
    return Error{ErrorCode::kResourceExhausted,
                 "caller " + caller + " has " + std::to_string(limit_) +
                     " requests in flight already (server --max-inflight-per-caller)"};
  ++n;
  return {};
}

void CallerGate::release(const std::string& caller) {
  if (limit_ <= 0) return;
  std::lock_guard lock(mutex_);
  --inflight_[caller];
}

}  // namespace i2p::service
