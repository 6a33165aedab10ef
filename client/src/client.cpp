#include "i2p/client/client.hpp"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <random>
#include <sstream>
#include <thread>

#include "i2p/api/convert.hpp"
#include "i2p/common/file.hpp"
#include "i2p/eval/harness.hpp"

namespace i2p::client {

namespace {

using Clock = std::chrono::steady_clock;

void summarise(BenchReport& r, double elapsed_s) {
  r.requests = static_cast<long>(r.records.size());
  r.ok = 0;
  r.errors.clear();
  std::vector<double> lat;
  double sq = 0, sd = 0, sp = 0, sc = 0, spp = 0, st = 0, sb = 0;
  long hits = 0;
  for (const auto& c : r.records) {
    if (c.code != 0) {
      ++r.errors[api::status_code_name(c.code)];
      if (r.first_error.empty()) r.first_error = api::status_code_name(c.code) + ": " + c.message;
      continue;
    }
    ++r.ok;
    lat.push_back(c.latency_ms);
    sq += static_cast<double>(c.timings.queue_us());
    sd += static_cast<double>(c.timings.decode_us());
    sp += static_cast<double>(c.timings.prepare_us());
    sc += static_cast<double>(c.timings.compute_us());
    spp += static_cast<double>(c.timings.postprocess_us());
    st += static_cast<double>(c.timings.total_us());
    sb += c.batch_size;
    hits += c.depth_from_cache;
  }
  r.duration_s = elapsed_s;
  r.throughput_rps = elapsed_s > 0 ? static_cast<double>(r.requests) / elapsed_s : 0;
  r.p50_ms = eval::percentile(lat, 50);  // numpy's linear percentile, as i2p-eval reports
  r.p90_ms = eval::percentile(lat, 90);
  r.p95_ms = eval::percentile(lat, 95);
  r.p99_ms = eval::percentile(lat, 99);
  r.max_ms = lat.empty() ? 0 : *std::max_element(lat.begin(), lat.end());
  double sum = 0;
  for (double l : lat) sum += l;
  const double n = static_cast<double>(std::max<long>(r.ok, 1));
  r.mean_ms = sum / n;
  r.server_queue_ms = sq / n / 1e3;
  r.server_decode_ms = sd / n / 1e3;
  r.server_prepare_ms = sp / n / 1e3;
  r.server_compute_ms = sc / n / 1e3;
  r.server_postprocess_ms = spp / n / 1e3;
  r.server_total_ms = st / n / 1e3;
  r.mean_batch_size = sb / n;
  r.cache_hit_ratio = static_cast<double>(hits) / n;
}

}  // namespace

Result<Security> load_security(const SecurityFiles& f) {
  Security s;
  s.tls = f.tls || !f.ca.empty() || !f.cert.empty() || !f.key.empty() || !f.server_name.empty();
  if (f.cert.empty() != f.key.empty()) return invalid_argument("--tls-cert and --tls-key go together");
  const std::pair<const std::string*, std::string*> pems[] = {
      {&f.ca, &s.ca_pem}, {&f.cert, &s.cert_pem}, {&f.key, &s.key_pem}};
  const char* flags[] = {"--tls-ca", "--tls-cert", "--tls-key"};
  for (size_t i = 0; i < 3; ++i) {
    if (pems[i].first->empty()) continue;
    auto text = read_file(*pems[i].first, flags[i]);
    if (!text) return text.error();
    if (text->find("-----BEGIN ") == std::string::npos)
      return invalid_argument(std::string(flags[i]) + " " + *pems[i].first + ": not a PEM file");
    *pems[i].second = std::move(*text);
  }
  s.server_name = f.server_name;
  if (!f.token_file.empty()) {
    auto text = read_file(f.token_file, "--token-file");
    if (!text) return text.error();
    s.token = *text;
  } else if (const char* env = f.token_from_env ? std::getenv("I2P_TOKEN") : nullptr) {
    s.token = env;
  }
  while (!s.token.empty() && std::isspace(static_cast<unsigned char>(s.token.back()))) s.token.pop_back();
  while (!s.token.empty() && std::isspace(static_cast<unsigned char>(s.token.front()))) s.token.erase(0, 1);
  if (s.token.find_first_of(" \t\r\n") != std::string::npos)
    return invalid_argument("the token holds white space (a token file holds the token alone)");
  return s;
}

void authorize(grpc::ClientContext& context, const Security& security) {
  if (!security.token.empty()) context.AddMetadata("authorization", "Bearer " + security.token);
}

std::shared_ptr<grpc::Channel> make_channel(const std::string& address, size_t max_message_bytes,
                                            int connection, const Security& security) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(static_cast<int>(max_message_bytes));
  args.SetMaxSendMessageSize(static_cast<int>(max_message_bytes));
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  // A name resolving to several addresses (a Kubernetes headless Service: dns:///i2p-server:50051) gets one
  // subchannel per address and calls spread round-robin over them, as fleet clients do.
  args.SetLoadBalancingPolicyName("round_robin");
  args.SetInt("i2p.connection", connection);  // distinct arguments: distinct channels, never shared
  if (!security.tls) return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
  grpc::SslCredentialsOptions tls;
  tls.pem_root_certs = security.ca_pem;
  tls.pem_private_key = security.key_pem;
  tls.pem_cert_chain = security.cert_pem;
  if (!security.server_name.empty()) args.SetSslTargetNameOverride(security.server_name);
  return grpc::CreateCustomChannel(address, grpc::SslCredentials(tls), args);
}

namespace {

// One caller's RegisterStream (bench --stream): frames sent one at a time, each answer read before the next
// frame; a broken stream is finished (its status is the call's) and the next call opens a new one.
class StreamCaller {
 public:
  StreamCaller(v1::Registration::Stub& stub, const BenchOptions& o) : stub_(stub), o_(o) {}
  ~StreamCaller() { close(); }
  grpc::Status call(const v1::RegisterRequest& request, v1::RegisterResponse* response) {
    if (!stream_) {
      ctx_ = std::make_unique<grpc::ClientContext>();
      // One deadline for the whole stream: the run's length and a call's timeout on top of it.
      const double run_s = o_.duration_s > 0 ? o_.duration_s
                                             : static_cast<double>(o_.requests + o_.warmup) * o_.timeout_ms /
                                                   1e3 / std::max(1, o_.concurrency);
      ctx_->set_deadline(std::chrono::system_clock::now() +
                         std::chrono::milliseconds(static_cast<long>(run_s * 1e3) + 2L * o_.timeout_ms));
      authorize(*ctx_, o_.security);
      stream_ = stub_.RegisterStream(ctx_.get());
    }
    if (!stream_->Write(request) || !stream_->Read(response)) {
      grpc::Status st = stream_->Finish();
      stream_.reset();
      return st.ok() ? grpc::Status(grpc::StatusCode::UNAVAILABLE, "the stream ended without an answer") : st;
    }
    if (response->has_error())
      return grpc::Status(static_cast<grpc::StatusCode>(response->error().code()),
                          response->error().message());
    return grpc::Status::OK;
  }

 private:
  void close() {
    if (!stream_) return;
    stream_->WritesDone();
    (void)stream_->Finish();
    stream_.reset();
  }
  v1::Registration::Stub& stub_;
  const BenchOptions& o_;
  std::unique_ptr<grpc::ClientContext> ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::RegisterRequest, v1::RegisterResponse>> stream_;
};

}  // namespace

Result<BenchReport> run_bench(const std::vector<v1::RegisterRequest>& requests, const BenchOptions& o,
                              const std::function<void(const BenchReport&)>& progress) {
  if (requests.empty()) return invalid_argument("bench: no requests to send");
  if (o.max_message_bytes < 1024 || o.max_message_bytes > (2047ull << 20))
    return invalid_argument("--max-message-mb must be in 1..2047");
  if (o.servers.empty()) return invalid_argument("bench: no --server");
  if (o.concurrency < 1) return invalid_argument("--concurrency must be >= 1");
  if (o.connections < 1) return invalid_argument("--connections must be >= 1");
  if (o.duration_s <= 0 && o.requests <= 0) return invalid_argument("give --duration or --requests");
  if (o.rps < 0) return invalid_argument("--rps must be >= 0");

  std::vector<std::unique_ptr<v1::Registration::Stub>> stubs;
  const int channels = std::max(o.connections, static_cast<int>(o.servers.size()));
  for (int k = 0; k < channels; ++k)
    stubs.push_back(v1::Registration::NewStub(
        make_channel(o.servers[k % o.servers.size()], o.max_message_bytes, k, o.security)));

  std::atomic<long> next_index{0};
  std::atomic<bool> stop{false};
  std::mutex mutex;
  BenchReport report;
  report.options = o;
  std::vector<double> ok_latency_ms, progress_latency;  // OK calls' latencies, for the progress line
  const long warmup = std::max(0L, o.warmup);
  Clock::time_point measure_start = Clock::now();
  bool measuring = warmup == 0;
  long warm_done = 0;

  // Open-loop schedule: the next send time, advanced by 1/rps or an exponential gap (Poisson arrivals).
  std::mt19937_64 rng(o.seed);
  std::exponential_distribution<double> gap(o.rps > 0 ? o.rps : 1.0);
  Clock::time_point next_send = Clock::now();
  std::mutex schedule_mutex;
  std::condition_variable stop_cv;  // wakes open-loop callers waiting for their send time when the run ends

  auto worker = [&](int w) {
    auto& stub = *stubs[static_cast<size_t>(w) % stubs.size()];
    StreamCaller streamer(stub, o);
    for (;;) {
      if (stop.load()) return;
      const long i = next_index.fetch_add(1);
      Clock::time_point when;
      if (o.rps > 0) {
        {
          std::lock_guard lock(schedule_mutex);
          when = next_send;
          const double g = o.arrival == Arrival::kPoisson ? gap(rng) : 1.0 / o.rps;
          next_send += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(g));
        }
        std::unique_lock lock(schedule_mutex);
        if (stop_cv.wait_until(lock, when, [&] { return stop.load(); })) return;
      }
      v1::RegisterRequest req = requests[static_cast<size_t>(i) % requests.size()];
      const std::string id = req.request_id() + "#" + std::to_string(i);
      req.set_request_id(id);
      v1::RegisterResponse resp;
      const auto sent = Clock::now();
      grpc::Status st;
      if (o.stream) {
        st = streamer.call(req, &resp);
      } else {
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(o.timeout_ms));
        authorize(ctx, o.security);
        st = stub.Register(&ctx, req, &resp);
      }
      const auto t1 = Clock::now();
      // Open loop: latency counts from the scheduled send time, so a client or server that falls behind the
      // rate shows up in the figures instead of silently lowering the rate (no coordinated omission).
      const auto t0 = o.rps > 0 ? std::min(when, sent) : sent;
      std::lock_guard lock(mutex);
      if (!measuring) {
        if (++warm_done >= warmup) {
          measuring = true;
          measure_start = Clock::now();
        }
        continue;
      }
      if (t0 < measure_start) continue;  // started during warm-up
      if (o.duration_s > 0 && std::chrono::duration<double>(t0 - measure_start).count() >= o.duration_s)
        continue;  // started after the measured window closed
      if (o.requests > 0 && static_cast<long>(report.records.size()) >= o.requests)
        continue;  // beyond the count
      CallRecord c;
      c.index = i;
      c.request_id = id;
      c.start_s = std::chrono::duration<double>(t0 - measure_start).count();
      c.latency_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
      c.code = static_cast<int>(st.error_code());
      c.message = st.error_message();
      if (st.ok()) {
        c.batch_size = resp.batch_size();
        c.depth_from_cache = resp.depth_from_cache();
        c.timings = resp.timings();
      }
      if (c.code == 0) ok_latency_ms.push_back(c.latency_ms);
      report.records.push_back(std::move(c));
      if (o.requests > 0 && static_cast<long>(report.records.size()) >= o.requests)
        stop = true;  // the supervisor wakes the rest
    }
  };

  std::vector<std::thread> threads;
  for (int w = 0; w < o.concurrency; ++w) threads.emplace_back(worker, w);
  // The supervisor: stops on --duration and reports progress.
  int tick = 0;
  for (;;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    bool done = stop.load();
    // Progress from counters and a copy of the OK latencies only: the records themselves (ids, messages,
    // timings) are not copied on every tick, and the callers wait on the lock only for that copy.
    std::optional<BenchReport> snap;
    {
      std::lock_guard lock(mutex);
      const double elapsed =
          measuring ? std::chrono::duration<double>(Clock::now() - measure_start).count() : 0;
      if (measuring && o.duration_s > 0 && elapsed >= o.duration_s) done = true;
      if (progress && (++tick % 5 == 0 || done)) {
        snap.emplace();
        snap->options = o;
        snap->requests = static_cast<long>(report.records.size());
        snap->ok = static_cast<long>(ok_latency_ms.size());
        snap->duration_s = elapsed;
        snap->throughput_rps = elapsed > 0 ? static_cast<double>(snap->requests) / elapsed : 0;
        progress_latency = ok_latency_ms;
      }
    }
    if (snap) {
      snap->p50_ms = eval::percentile(progress_latency, 50);
      snap->p99_ms = eval::percentile(progress_latency, 99);
      progress(*snap);
    }
    if (done) break;
  }
  {
    std::lock_guard lock(schedule_mutex);
    stop = true;
  }
  stop_cv.notify_all();
  double elapsed = std::chrono::duration<double>(Clock::now() - measure_start).count();
  if (o.duration_s > 0)
    elapsed = std::min(elapsed, o.duration_s);  // calls counted are those started in the window
  for (auto& t : threads) t.join();
  std::lock_guard lock(mutex);
  // Calls in flight when a --duration run ended are recorded too; the rate uses the measured window.
  summarise(report, elapsed);
  return report;
}

std::string progress_line(const BenchReport& r) {
  char buf[200];
  std::snprintf(buf, sizeof buf,
                "[%6.1f s] %ld calls, %ld ok, %ld errors, %.1f calls/s, p50 %.1f ms, p99 %.1f ms",
                r.duration_s, r.requests, r.ok, r.requests - r.ok, r.throughput_rps, r.p50_ms, r.p99_ms);
  return buf;
}

std::string format_summary(const BenchReport& r) {
  std::ostringstream s;
  char buf[256];
  s << "Summary:\n";
  std::snprintf(buf, sizeof buf, "  calls         %ld (ok %ld, errors %ld) in %.2f s\n", r.requests, r.ok,
                r.requests - r.ok, r.duration_s);
  s << buf;
  std::string rate = "closed loop";
  if (r.options.rps > 0) {
    char rb[64];
    std::snprintf(rb, sizeof rb, "%s arrivals at %g calls/s",
                  r.options.arrival == Arrival::kPoisson ? "poisson" : "constant", r.options.rps);
    rate = rb;
  }
  std::snprintf(buf, sizeof buf, "  throughput    %.1f calls/s   concurrency %d, connections %d, %s\n",
                r.throughput_rps, r.options.concurrency, r.options.connections, rate.c_str());
  s << buf;
  std::snprintf(buf, sizeof buf,
                "  latency (ms)  p50 %.2f  p90 %.2f  p95 %.2f  p99 %.2f  max %.2f  mean %.2f\n", r.p50_ms,
                r.p90_ms, r.p95_ms, r.p99_ms, r.max_ms, r.mean_ms);
  s << buf;
  std::snprintf(
      buf, sizeof buf,
      "  server (ms)   queue %.2f  decode %.2f  prepare %.2f  compute %.2f  postprocess %.3f  total %.2f\n",
      r.server_queue_ms, r.server_decode_ms, r.server_prepare_ms, r.server_compute_ms,
      r.server_postprocess_ms, r.server_total_ms);
  s << buf;
  std::snprintf(buf, sizeof buf, "  batch size    mean %.2f      depth cache hit ratio %.3f\n",
                r.mean_batch_size, r.cache_hit_ratio);
  s << buf;
  if (!r.errors.empty()) {
    s << "  errors       ";
    for (const auto& [code, n] : r.errors) s << " " << code << " " << n;
    s << "\n  first error   " << r.first_error << "\n";
  }
  return s.str();
}

std::string report_json(const BenchReport& r) {
  nlohmann::json j;
  j["requests"] = r.requests;
  j["ok"] = r.ok;
  j["errors"] = r.errors;
  j["duration_s"] = r.duration_s;
  j["throughput_rps"] = r.throughput_rps;
  j["latency_ms"] = {{"p50", r.p50_ms}, {"p90", r.p90_ms}, {"p95", r.p95_ms},
                     {"p99", r.p99_ms}, {"max", r.max_ms}, {"mean", r.mean_ms}};
  j["server_ms"] = {{"queue", r.server_queue_ms},
                    {"decode", r.server_decode_ms},
                    {"prepare", r.server_prepare_ms},
                    {"compute", r.server_compute_ms},
                    {"postprocess", r.server_postprocess_ms},
                    {"total", r.server_total_ms}};
  j["mean_batch_size"] = r.mean_batch_size;
  j["cache_hit_ratio"] = r.cache_hit_ratio;
  j["first_error"] = r.first_error;
  j["concurrency"] = r.options.concurrency;
  j["connections"] = r.options.connections;
  j["rps"] = r.options.rps;
  j["arrival"] = r.options.arrival == Arrival::kPoisson ? "poisson" : "constant";
  j["warmup"] = r.options.warmup;
  j["servers"] = r.options.servers;
  return j.dump(2);
}

Status write_csv(const std::filesystem::path& path, const BenchReport& r) {
  std::ofstream f(path);
  if (!f) return io_error("could not write " + path.string());
  f << "index,request_id,start_s,latency_ms,code,batch_size,depth_from_cache,queue_us,decode_us,prepare_us,"
       "compute_us,"
       "postprocess_us,total_us\n";
  for (const auto& c : r.records)
    f << c.index << ',' << c.request_id << ',' << c.start_s << ',' << c.latency_ms << ','
      << api::status_code_name(c.code) << ',' << c.batch_size << ',' << c.depth_from_cache << ','
      << c.timings.queue_us() << ',' << c.timings.decode_us() << ',' << c.timings.prepare_us() << ','
      << c.timings.compute_us() << ',' << c.timings.postprocess_us() << ',' << c.timings.total_us() << '\n';
  return f ? Status{} : io_error("could not write " + path.string());
}

data::ImageRgb8 overlay(const data::ImageRgb8& image, const geometry::PinholeCamera& camera,
                        const data::PointCloud& cloud, const geometry::Pose& T_cam_cloud,
                        const std::optional<geometry::Pose>& T_gt) {
  auto panel = [&](const geometry::Pose& T, const char* label) {
    cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
    cv::Mat out = rgb.clone() * 0.55;
    const Eigen::Matrix3Xf p = T.apply(cloud.xyz_m);
    // Far points first so near ones stay on top; depth colour: 2 m red .. 50 m blue (log scale).
    std::vector<std::pair<float, cv::Point>> pts;
    for (Eigen::Index i = 0; i < p.cols(); ++i) {
      const float z = p(2, i);
      if (z < 0.5f) continue;
      const double u = camera.fx * p(0, i) / z + camera.cx, v = camera.fy * p(1, i) / z + camera.cy;
      if (u < 0 || v < 0 || u >= image.width || v >= image.height) continue;
      pts.push_back({z, cv::Point(static_cast<int>(u), static_cast<int>(v))});
    }
    std::sort(pts.begin(), pts.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    for (const auto& [z, pt] : pts) {
      const double t = std::clamp(std::log(z / 2.0) / std::log(25.0), 0.0, 1.0);
      cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(static_cast<int>(t * 120), 255, 255)), c;
      cv::cvtColor(hsv, c, cv::COLOR_HSV2RGB);
      const auto col = c.at<cv::Vec3b>(0, 0);
      cv::circle(out, pt, image.width > 800 ? 2 : 1, cv::Scalar(col[0], col[1], col[2]), cv::FILLED);
    }
    cv::putText(out, label, cv::Point(6, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1,
                cv::LINE_AA);
    return out;
  };
  cv::Mat result = panel(T_cam_cloud, "estimate");
  if (T_gt) cv::vconcat(result, panel(*T_gt, "ground truth"), result);
  data::ImageRgb8 img{result.cols, result.rows, {}};
  img.rgb.assign(result.data, result.data + result.total() * 3);
  return img;
}

}  // namespace i2p::client
