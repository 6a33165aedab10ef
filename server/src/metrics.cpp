#include "i2p/service/metrics.hpp"

#include <prometheus/text_serializer.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <sstream>

#include "i2p/engines/geometric_engine.hpp"

namespace i2p::service {

namespace {

// The geometric engine's smoothing threshold of the prior's pixel noise (one definition: its settings).
const double kSmoothAboveNoise = engines::GeometricSettings{}.lift_smooth_above_noise;
// Bucket edges of i2p_prior_pixel_noise, one of them the threshold (sorted, whatever its value).
prometheus::Histogram::BucketBoundaries pixel_noise_buckets() {
  prometheus::Histogram::BucketBoundaries b{0.005, 0.01, 0.0125, 0.015, 0.0175, kSmoothAboveNoise,
                                            0.025, 0.03, 0.04,   0.06};
  std::sort(b.begin(), b.end());
  b.erase(std::unique(b.begin(), b.end()), b.end());
  return b;
}
std::string smooth_above_text() {
  std::ostringstream o;
  o << kSmoothAboveNoise;
  return o.str();
}

prometheus::MetricFamily gauge_family(const std::string& name, const std::string& help, double value,
                                      prometheus::MetricType type = prometheus::MetricType::Gauge) {
  prometheus::MetricFamily f;
  f.name = name;
  f.help = help;
  f.type = type;
  prometheus::ClientMetric m;
  if (type == prometheus::MetricType::Counter)
    m.counter.value = value;
  else
    m.gauge.value = value;
  f.metric.push_back(m);
  return f;
}

}  // namespace

double resident_memory_bytes() {
  std::ifstream statm("/proc/self/statm");
  double total_pages = 0, resident_pages = 0;
  if (!(statm >> total_pages >> resident_pages)) return 0;
  return resident_pages * static_cast<double>(sysconf(_SC_PAGESIZE));
}

class Metrics::StateCollectable : public prometheus::Collectable {
 public:
  std::vector<prometheus::MetricFamily> Collect() const override {
    StateSnapshot s;
    {
      std::lock_guard lock(mutex_);
      if (source_) s = source_();
    }
    std::vector<prometheus::MetricFamily> out;
    out.push_back(gauge_family("i2p_queue_depth", "Requests admitted and not yet in a batch", s.queue_depth));
    out.push_back(
        gauge_family("i2p_inflight_requests", "Requests received and not yet answered", s.inflight_requests));
    prometheus::MetricFamily lookups;
    lookups.name = "i2p_depth_cache_lookups_total";
    lookups.help = "Depth-prior cache lookups by result (hits + misses = lookups)";
    lookups.type = prometheus::MetricType::Counter;
    for (const auto& [label, value] : {std::pair{"hit", s.cache.hits}, std::pair{"miss", s.cache.misses}}) {
      prometheus::ClientMetric m;
      m.label.push_back({"result", label});
      m.counter.value = static_cast<double>(value);
      lookups.metric.push_back(m);
    }
    out.push_back(lookups);
    out.push_back(gauge_family("i2p_depth_cache_evictions_total",
                               "Depth priors evicted to stay within the byte budget",
                               static_cast<double>(s.cache.evictions), prometheus::MetricType::Counter));
    out.push_back(gauge_family("i2p_depth_cache_bytes", "Bytes held by the depth-prior cache",
                               static_cast<double>(s.cache.bytes)));
    out.push_back(gauge_family("i2p_depth_cache_capacity_bytes", "Byte budget of the depth-prior cache",
                               static_cast<double>(s.cache.capacity_bytes)));
    out.push_back(gauge_family("process_resident_memory_bytes", "Resident memory size in bytes",
                               resident_memory_bytes()));
    if (s.remote_configured) {
      prometheus::MetricFamily remote;
      remote.name = "i2p_depth_cache_remote_lookups_total";
      remote.help = "Lookups in the shared (Redis) tier after a local miss, by result";
      remote.type = prometheus::MetricType::Counter;
      for (const auto& [label, value] :
           {std::pair{"hit", s.remote_hits}, std::pair{"miss", s.remote_misses}}) {
        prometheus::ClientMetric m;
        m.label.push_back({"result", label});
        m.counter.value = static_cast<double>(value);
        remote.metric.push_back(m);
      }
      out.push_back(remote);
      out.push_back(gauge_family("i2p_depth_cache_remote_errors_total",
                                 "Operations on the shared tier that failed (the local cache served instead)",
                                 static_cast<double>(s.remote_errors), prometheus::MetricType::Counter));
      out.push_back(gauge_family("i2p_depth_cache_remote_up",
                                 "1 when the last operation reached the shared tier",
                                 s.remote_up ? 1.0 : 0.0));
    }
    return out;
  }
  void set(std::function<StateSnapshot()> source) {
    std::lock_guard lock(mutex_);
    source_ = std::move(source);
  }

 private:
  mutable std::mutex mutex_;
  std::function<StateSnapshot()> source_;
};

const std::vector<double>& Metrics::latency_buckets() {
  static const std::vector<double> b = {0.0005, 0.001, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03,
                                        0.04,   0.05,  0.075, 0.1,   0.125, 0.15,   0.2,  0.25,  0.3,  0.4,
                                        0.5,    0.75,  1.0,   1.5,   2.0,   3.0,    5.0,  10.0};
  return b;
}

Metrics::Metrics()
    : registry_(std::make_shared<prometheus::Registry>()), state_(std::make_shared<StateCollectable>()) {
  requests_ =
      &prometheus::BuildCounter()
           .Name("i2p_requests_total")
           .Help(
               "Requests answered, by gRPC method, status code and caller (a name from --auth-tokens, "
               "anonymous without it, unauthenticated when refused for the token)")
           .Register(*registry_);
  request_duration_ = &prometheus::BuildHistogram()
                           .Name("i2p_request_duration_seconds")
                           .Help("Server-side time from arrival to answer")
                           .Register(*registry_);
  queue_ = &prometheus::BuildHistogram()
                .Name("i2p_queue_duration_seconds")
                .Help("Time a request waited for a preparation worker and for a batch")
                .Register(*registry_)
                .Add({}, latency_buckets());
  auto& stages = prometheus::BuildHistogram()
                     .Name("i2p_stage_duration_seconds")
                     .Help("Time per request in each stage (compute: the whole batch the request ran in)")
                     .Register(*registry_);
  const char* names[] = {"decode", "prepare", "compute", "postprocess"};
  for (size_t i = 0; i < 4; ++i) stages_[i] = &stages.Add({{"stage", names[i]}}, latency_buckets());
  batch_ = &prometheus::BuildHistogram()
                .Name("i2p_batch_size")
                .Help("Requests per executed batch")
                .Register(*registry_)
                .Add({}, prometheus::Histogram::BucketBoundaries{1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64});
  results_ = &prometheus::BuildCounter()
                  .Name("i2p_results_total")
                  .Help("Poses computed, by engine and whether the engine was confident in them")
                  .Register(*registry_);
  uncertain_ = &prometheus::BuildCounter()
                    .Name("i2p_uncertain_total")
                    .Help(
                        "Poses the engine was not confident in, by engine and reason (the response's "
                        "uncertain_reason: too_few_points, prior_disagrees, ambiguous_along_axis, ...)")
                    .Register(*registry_);
  agreement_ = &prometheus::BuildHistogram()
                    .Name("i2p_prior_agreement")
                    .Help(
                        "The depth prior's agreement with each computed pose (share of visible cloud points; "
                        "the main term of the geometric engine's confident flag; its correct poses mostly "
                        "agree >= 0.70)")
                    .Register(*registry_);
  pixel_noise_ =
      &prometheus::BuildHistogram()
           .Name("i2p_prior_pixel_noise")
           .Help(
               "The depth prior's measured pixel noise per request (robust std of log depth against its "
               "neighbours; the geometric engine smooths the prior above its lift_smooth_above_noise, " +
               smooth_above_text() + ")")
           .Register(*registry_);
}

void Metrics::result(const std::string& engine, bool confident, std::optional<double> agreement,
                     std::optional<double> pixel_noise_log, const std::string& uncertain_reason) {
  prometheus::Counter* counter;
  prometheus::Histogram* histogram = nullptr;
  prometheus::Histogram* noise_histogram = nullptr;
  {
    std::lock_guard lock(mutex_);
    if (!result_counters_.count({engine, true}))  // both series from an engine's first result, so a ratio of
      for (bool c : {true, false})                // the two exists while one of them is still 0
        result_counters_.emplace(std::pair{engine, c},
                                 &results_->Add({{"engine", engine}, {"confident", c ? "true" : "false"}}));
    counter = result_counters_.at({engine, confident});
    if (!confident) {  // reasons are engines::UncertainReason's names: a bounded set
      const std::string reason = uncertain_reason.empty() ? "not_confident" : uncertain_reason;
      auto hit = uncertain_counters_.find({engine, reason});
      if (hit == uncertain_counters_.end())
        hit = uncertain_counters_
                  .emplace(std::pair{engine, reason},
                           &uncertain_->Add({{"engine", engine}, {"reason", reason}}))
                  .first;
      hit->second->Increment();
    }
    // The engine's series of a per-engine histogram family, added on its first observation.
    auto series = [&](std::map<std::string, prometheus::Histogram*>& made,
                      prometheus::Family<prometheus::Histogram>& family,
                      const prometheus::Histogram::BucketBoundaries& buckets) {
      auto hit = made.find(engine);
      if (hit == made.end()) hit = made.emplace(engine, &family.Add({{"engine", engine}}, buckets)).first;
      return hit->second;
    };
    if (agreement)
      histogram = series(agreement_histograms_, *agreement_,
                         {0.3, 0.4, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95});
    // Simulated priors: default 0.012-0.015, KITTI's 0.015-0.019, poor 0.024-0.030; a bucket edge at the
    // geometric engine's smoothing threshold.
    if (pixel_noise_log)
      noise_histogram = series(pixel_noise_histograms_, *pixel_noise_, pixel_noise_buckets());
  }
  counter->Increment();
  if (histogram) histogram->Observe(*agreement);
  if (noise_histogram) noise_histogram->Observe(*pixel_noise_log);
}

void Metrics::request_done(const std::string& method, const std::string& code, double seconds,
                           const std::string& caller) {
  prometheus::Counter* counter;
  prometheus::Histogram* histogram;
  {
    std::lock_guard lock(mutex_);
    auto key = std::tuple{method, code, caller};
    auto it = request_counters_.find(key);
    if (it == request_counters_.end())
      it = request_counters_
               .emplace(key, &requests_->Add({{"method", method}, {"code", code}, {"caller", caller}}))
               .first;
    counter = it->second;
    auto hit = request_histograms_.find(method);
    if (hit == request_histograms_.end())
      hit = request_histograms_
                .emplace(method, &request_duration_->Add({{"method", method}}, latency_buckets()))
                .first;
    histogram = hit->second;
  }
  counter->Increment();
  histogram->Observe(seconds);
}

std::shared_ptr<prometheus::Collectable> Metrics::state_collectable() const { return state_; }

void Metrics::set_state_source(std::function<StateSnapshot()> source) { state_->set(std::move(source)); }

std::string Metrics::text() const {
  auto families = registry_->Collect();
  auto more = state_->Collect();
  families.insert(families.end(), more.begin(), more.end());
  std::ostringstream out;
  prometheus::TextSerializer().Serialize(out, families);
  return out.str();
}

}  // namespace i2p::service
