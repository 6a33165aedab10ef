// The service's Prometheus metrics. Names are a contract with the dashboards (deploy/grafana) and must not
// change: i2p_requests_total{method,code,caller}, i2p_request_duration_seconds{method},
// i2p_queue_duration_seconds, i2p_stage_duration_seconds{stage}, i2p_batch_size, i2p_queue_depth,
// i2p_inflight_requests, i2p_depth_cache_lookups_total{result}, i2p_depth_cache_evictions_total,
// i2p_depth_cache_bytes, i2p_depth_cache_capacity_bytes, i2p_results_total{engine,confident},
// i2p_uncertain_total{engine,reason},
// i2p_prior_agreement{engine}, i2p_prior_pixel_noise{engine}, process_resident_memory_bytes; with a shared
// (Redis) tier also i2p_depth_cache_remote_lookups_total{result}, i2p_depth_cache_remote_errors_total,
// i2p_depth_cache_remote_up. Durations in seconds (base units).
#pragma once

#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <array>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "i2p/service/depth_cache.hpp"

namespace i2p::service {

enum class Stage { kDecode, kPrepare, kCompute, kPostprocess };

// Values read at scrape time (gauges and the cache's own counters).
struct StateSnapshot {
  double queue_depth = 0;        // admitted, not yet in a batch
  double inflight_requests = 0;  // received, not yet answered
  double ready_requests = 0;     // prepared and waiting for a lane (part of queue_depth)
  DepthCacheStats cache;
  bool remote_configured = false;
  std::uint64_t remote_hits = 0, remote_misses = 0, remote_errors = 0;
  bool remote_up = false;
};

class Metrics {
 public:
  Metrics();

  // Latency buckets (seconds): fine around milliseconds, with a bucket at the 100 ms objective.
  static const std::vector<double>& latency_buckets();

  // caller: the name the token file gives the caller (auth.hpp's kAnonymousCaller without tokens).
  void request_done(const std::string& method, const std::string& code, double seconds,
                    const std::string& caller = "anonymous");
  void queue_time(double seconds) { queue_->Observe(seconds); }
  void stage_time(Stage stage, double seconds) { stages_[static_cast<size_t>(stage)]->Observe(seconds); }
  void batch(size_t size) { batch_->Observe(static_cast<double>(size)); }
  // One computed result: whether the engine was confident, and the prior agreement that flag rests on (when
  // the engine reports one). A rising share of not-confident results is the first sign of a drifting depth
  // prior or a broken calibration. pixel_noise_log: the prior's measured pixel noise (geometric's
  // prior_pixel_noise_log diagnostic), where the engine reports it.
  // uncertain_reason: engines::uncertain_reason_name of the result ("" when confident), counted in
  // i2p_uncertain_total{engine,reason}.
  void result(const std::string& engine, bool confident, std::optional<double> agreement,
              std::optional<double> pixel_noise_log = std::nullopt, const std::string& uncertain_reason = "");
  void set_state_source(std::function<StateSnapshot()> source);

  // The registry behind the exposer (histograms and counters) and a collectable for the scrape-time values.
  std::shared_ptr<prometheus::Registry> registry() const { return registry_; }
  std::shared_ptr<prometheus::Collectable> state_collectable() const;
  // Everything in Prometheus's text format, as a scrape would see it.
  std::string text() const;

 private:
  class StateCollectable;
  std::shared_ptr<prometheus::Registry> registry_;
  std::shared_ptr<StateCollectable> state_;
  prometheus::Family<prometheus::Counter>* requests_;
  prometheus::Family<prometheus::Histogram>* request_duration_;
  prometheus::Histogram* queue_;
  std::array<prometheus::Histogram*, 4> stages_{};
  prometheus::Histogram* batch_;
  std::mutex mutex_;  // guards the lazily added label sets below
  std::map<std::tuple<std::string, std::string, std::string>, prometheus::Counter*> request_counters_;
  std::map<std::string, prometheus::Histogram*> request_histograms_;
  prometheus::Family<prometheus::Counter>* results_;
  prometheus::Family<prometheus::Histogram>* agreement_;
  std::map<std::pair<std::string, bool>, prometheus::Counter*> result_counters_;
  prometheus::Family<prometheus::Counter>* uncertain_;
  std::map<std::pair<std::string, std::string>, prometheus::Counter*> uncertain_counters_;
  std::map<std::string, prometheus::Histogram*> agreement_histograms_;
  prometheus::Family<prometheus::Histogram>* pixel_noise_;
  std::map<std::string, prometheus::Histogram*> pixel_noise_histograms_;
};

// Resident set size of this process in bytes (/proc/self/statm), 0 when unavailable.
double resident_memory_bytes();

}  // namespace i2p::service
