#include "i2p/service/admission.hpp"

#include <algorithm>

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

}  // namespace i2p::service
