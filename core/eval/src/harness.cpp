#include "i2p/eval/harness.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

namespace i2p::eval {

void GroundTruthTable::put(const std::string& id, const geometry::Pose& T) {
  std::lock_guard<std::mutex> lock(mutex_);
  table_[id] = T;
}

std::optional<geometry::Pose> GroundTruthTable::get(const std::string& id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = table_.find(id);
  if (it == table_.end()) return std::nullopt;
  return it->second;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = std::clamp(q, 0.0, 100.0) / 100.0 * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<size_t>(pos);
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

namespace {

class ProgressBar {
 public:
  ProgressBar(size_t total, bool enabled) : total_(total), enabled_(enabled && isatty(STDERR_FILENO)) {}
  void update(size_t done, size_t successes) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    constexpr int kWidth = 30;
    const int filled = total_ ? static_cast<int>(kWidth * done / total_) : kWidth;
    const double secs = std::chrono::duration<double>(now - start_).count();
    std::fprintf(stderr, "\r[%s%s] %zu/%zu  acc %.1f%%  %.1f samples/s ",
                 std::string(static_cast<size_t>(filled), '#').c_str(),
                 std::string(static_cast<size_t>(kWidth - filled), '.').c_str(), done, total_,
                 done ? 100.0 * static_cast<double>(successes) / static_cast<double>(done) : 0.0,
                 secs > 0 ? static_cast<double>(done) / secs : 0.0);
    if (done == total_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  size_t total_;
  bool enabled_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(), last_{};
};

}  // namespace

Result<EvalReport> evaluate(const engines::Engine& engine, const SampleSource& source,
                            GroundTruthTable& ground_truth, const EvalOptions& options) {
  const size_t n = source.size();
  if (n == 0) return invalid_argument("the dataset has no samples");
  const size_t batch = static_cast<size_t>(std::max(1, options.batch));
  const size_t batches = (n + batch - 1) / batch;
  std::vector<SampleRecord> records(n);
  std::atomic<size_t> next_batch{0}, done{0}, successes{0};
  std::mutex error_mutex, progress_mutex;
  std::optional<Error> first_error;
  ProgressBar bar(n, options.progress);

  auto worker = [&] {
    for (size_t b = next_batch++; b < batches; b = next_batch++) {
      {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (first_error) return;
      }
      const size_t begin = b * batch, end = std::min(n, begin + batch);
      std::vector<data::Sample> samples;
      for (size_t i = begin; i < end; ++i) {
        auto s = source.sample(i);
        if (!s) {
          std::lock_guard<std::mutex> lock(error_mutex);
          if (!first_error) first_error = s.error();
          return;
        }
        ground_truth.put(s->input.id, s->T_cam_cloud_gt);
        if (options.init_from_ground_truth) s->input.T_cam_cloud_init = s->T_cam_cloud_gt;
        samples.push_back(std::move(*s));
      }
      std::vector<const data::RegistrationInput*> inputs;
      for (const auto& s : samples) inputs.push_back(&s.input);
      const auto t0 = std::chrono::steady_clock::now();
      auto results = engine.register_batch(inputs);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (results.size() != samples.size()) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!first_error)
          first_error = Error{ErrorCode::kInternal, "engine " + engine.name() + " returned " +
                                                        std::to_string(results.size()) + " results for " +
                                                        std::to_string(samples.size()) + " inputs"};
        return;
      }
      for (size_t k = 0; k < samples.size(); ++k) {
        SampleRecord& r = records[begin + k];
        r.id = samples[k].input.id;
        r.frame_id = samples[k].frame_id;
        r.result = std::move(results[k]);
        for (const auto& d : samples[k].diagnostics) r.result.diagnostics.push_back(d);
        const geometry::Pose pred = r.result.status.ok() ? r.result.T_cam_cloud : geometry::Pose{};
        r.error = geometry::pose_error(pred, samples[k].T_cam_cloud_gt, options.thresholds);
        r.centre_error_cam_m = geometry::centre_error_cam_m(pred, samples[k].T_cam_cloud_gt);
        const Eigen::AngleAxisd rot_err(pred.rotation() * samples[k].T_cam_cloud_gt.rotation().transpose());
        r.rotation_error_cam_deg = rot_err.axis() * rot_err.angle() * 180.0 / M_PI;
        if (!r.result.status.ok()) r.error.success = false;
        r.latency_ms = ms / static_cast<double>(samples.size());
        if (r.error.success) ++successes;
      }
      done += samples.size();
      std::lock_guard<std::mutex> lock(progress_mutex);
      bar.update(done, successes);
    }
  };
  const int threads = std::max(1, options.threads);
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (first_error) return *first_error;

  EvalReport rep;
  rep.engine = engine.name();
  rep.data = source.data_name();
  rep.prior = source.prior_label();
  rep.scene = source.scene_label();
  std::vector<geometry::PoseError> errors;
  std::vector<double> latencies;
  int confident = 0, confidently_wrong = 0, succeeded = 0, successes_not_confident = 0;
  for (const auto& r : records) {
    errors.push_back(r.error);
    latencies.push_back(r.latency_ms);
    rep.engine_errors += r.result.status.ok() ? 0 : 1;
    confident += r.result.confident ? 1 : 0;
    confidently_wrong += r.result.confident && !r.error.success;
    succeeded += r.error.success;
    successes_not_confident += r.error.success && !r.result.confident;
    if (!r.result.confident)
      ++rep.uncertain_reasons[engines::uncertain_reason_name(engines::uncertain_reason(r.result))];
  }
  rep.summary = geometry::summarize(errors);
  rep.latency_ms_median = percentile(latencies, 50);
  rep.latency_ms_p95 = percentile(latencies, 95);
  rep.confident_percent = 100.0 * confident / static_cast<double>(n);
  rep.confidently_wrong_percent = 100.0 * confidently_wrong / static_cast<double>(n);
  rep.successes_not_confident_percent = succeeded ? 100.0 * successes_not_confident / succeeded : 0.0;
  rep.records = std::move(records);
  return rep;
}

std::string format_table(const EvalReport& r) {
  std::ostringstream o;
  o << std::fixed;
  o << "| engine | data | prior | n | RTE (m) | RRE (deg) | RRE geodesic (deg) | Acc (%) | latency ms median "
       "/ p95 |\n";
  o << "|---|---|---|---|---|---|---|---|---|\n";
  o << "| " << r.engine << " | " << r.data << (r.scene.empty() ? "" : " (" + r.scene + ")") << " | "
    << r.prior << " | " << r.summary.n << " | " << std::setprecision(3) << r.summary.rte_m.mean << " +- "
    << r.summary.rte_m.std << " | " << std::setprecision(2) << r.summary.rre_deg.mean << " +- "
    << r.summary.rre_deg.std << " | " << r.summary.rre_geodesic_deg.mean << " +- "
    << r.summary.rre_geodesic_deg.std << " | " << r.summary.acc_percent << " | " << std::setprecision(3)
    << r.latency_ms_median << " / " << r.latency_ms_p95 << " |\n";
  o << std::setprecision(1) << "confident " << r.confident_percent << " %: confidently wrong "
    << r.confidently_wrong_percent << " % of the samples, " << r.successes_not_confident_percent
    << " % of the successes not confident";
  for (const auto& [reason, count] : r.uncertain_reasons) o << "; " << reason << " " << count;
  o << "\n";
  if (r.engine_errors > 0) {
    o << "engine errors: " << r.engine_errors << " inputs (counted as failures)";
    for (const auto& rec : r.records)
      if (!rec.result.status.ok()) {
        o << "; first, " << rec.id << ": " << to_string(rec.result.status.error().code) << ": "
          << rec.result.status.error().message;
        break;
      }
    o << "\n";
  }
  return o.str();
}

std::string report_json(const EvalReport& r) {
  nlohmann::json j;
  j["engine"] = r.engine;
  j["data"] = r.data;
  j["prior"] = r.prior;
  if (!r.scene.empty()) j["scene"] = r.scene;
  j["n"] = r.summary.n;
  j["rte_mean_m"] = r.summary.rte_m.mean;
  j["rte_std_m"] = r.summary.rte_m.std;
  j["rre_mean_deg"] = r.summary.rre_deg.mean;
  j["rre_std_deg"] = r.summary.rre_deg.std;
  j["rre_geodesic_mean_deg"] = r.summary.rre_geodesic_deg.mean;
  j["rre_geodesic_std_deg"] = r.summary.rre_geodesic_deg.std;
  j["acc_percent"] = r.summary.acc_percent;
  j["latency_ms_median"] = r.latency_ms_median;
  j["latency_ms_p95"] = r.latency_ms_p95;
  j["engine_errors"] = r.engine_errors;
  j["confident_percent"] = r.confident_percent;
  j["confidently_wrong_percent"] = r.confidently_wrong_percent;
  j["successes_not_confident_percent"] = r.successes_not_confident_percent;
  j["uncertain_reasons"] = r.uncertain_reasons;
  return j.dump(2);
}

Status write_json(const std::filesystem::path& path, const EvalReport& report) {
  std::ofstream out(path);
  if (!out) return io_error("--json: cannot write " + path.string());
  out << report_json(report) << "\n";
  return {};
}

Status write_csv(const std::filesystem::path& path, const EvalReport& report) {
  std::ofstream out(path);
  if (!out) return io_error("--csv: cannot write " + path.string());
  out << "id,frame,rte_m,rre_deg,rre_geodesic_deg,success,latency_ms,fitness,confident,iterations,stages_us,"
         "error,centre_dx_cam_m,centre_dy_cam_m,centre_dz_cam_m,rot_x_cam_deg,rot_y_cam_deg,rot_z_cam_deg,"
         "agreement,uncertain_reason,diagnostics\n";
  out << std::setprecision(9);
  for (const auto& r : report.records) {
    std::string err = r.result.status.ok() ? "" : r.result.status.error().message;
    std::replace(err.begin(), err.end(), ',', ';');
    std::string stages;  // "stage=us;stage=us"
    for (const auto& st : r.result.stages)
      stages += (stages.empty() ? "" : ";") + st.stage + "=" + std::to_string(static_cast<long>(st.us));
    out << r.id << "," << r.frame_id << "," << r.error.rte_m << "," << r.error.rre_deg << ","
        << r.error.rre_geodesic_deg << "," << (r.error.success ? 1 : 0) << "," << r.latency_ms << ","
        << r.result.fitness << "," << (r.result.confident ? 1 : 0) << "," << r.result.iterations << ","
        << stages << "," << err << "," << r.centre_error_cam_m.x() << "," << r.centre_error_cam_m.y() << ","
        << r.centre_error_cam_m.z() << "," << r.rotation_error_cam_deg.x() << ","
        << r.rotation_error_cam_deg.y() << "," << r.rotation_error_cam_deg.z() << ","
        << (r.result.agreement ? std::to_string(*r.result.agreement) : std::string()) << ","
        << engines::uncertain_reason_name(engines::uncertain_reason(r.result)) << ",";
    for (size_t k = 0; k < r.result.diagnostics.size(); ++k)  // "name=value;name=value"
      out << (k ? ";" : "") << r.result.diagnostics[k].first << "=" << r.result.diagnostics[k].second;
    out << "\n";
  }
  return {};
}

}  // namespace i2p::eval
