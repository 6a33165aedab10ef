#include "i2p/service/server.hpp"

#include "i2p/service/admission.hpp"
#include "i2p/service/auth.hpp"
#include "i2p/service/remote_store.hpp"
#include "i2p/service/request_prep.hpp"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <cctype>
#include <optional>
#include <condition_variable>
#include <deque>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "i2p/api/convert.hpp"
#include "i2p/api/limits.hpp"
#include "i2p/common/text.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/data/random.hpp"
#include "grpc/health/v1/health.grpc.pb.h"
#include "i2p/v1/registration.grpc.pb.h"

#ifndef I2P_VERSION
#define I2P_VERSION "0.0.0"
#endif

namespace i2p::service {

namespace v1 = ::i2p::v1;
using Clock = std::chrono::steady_clock;

std::string build_version() { return I2P_VERSION; }

namespace {

grpc::StatusCode to_grpc(ErrorCode c) {
  switch (c) {
    case ErrorCode::kInvalidArgument: return grpc::StatusCode::INVALID_ARGUMENT;
    case ErrorCode::kNotFound: return grpc::StatusCode::NOT_FOUND;
    case ErrorCode::kUnimplemented: return grpc::StatusCode::UNIMPLEMENTED;
    case ErrorCode::kIoError:
    case ErrorCode::kInternal: return grpc::StatusCode::INTERNAL;
  }
  return grpc::StatusCode::INTERNAL;
}
grpc::Status to_grpc(const Error& e) { return {to_grpc(e.code), e.message}; }

std::int64_t us_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration_cast<std::chrono::microseconds>(b - a).count();
}
double seconds(std::int64_t us) { return static_cast<double>(us) * 1e-6; }

// A PEM file's text (`flag` names it in errors).
Result<std::string> read_pem(const std::filesystem::path& path, const std::string& flag) {
  std::ifstream f(path);
  if (!f) return not_found(flag + " " + path.string() + ": cannot be read");
  std::ostringstream s;
  s << f.rdbuf();
  if (s.str().find("-----BEGIN ") == std::string::npos)
    return invalid_argument(flag + " " + path.string() + ": not a PEM file (no -----BEGIN line)");
  return s.str();
}

// One request's trip through the pipeline.
struct Job {
  std::string method;
  const v1::RegisterRequest* request = nullptr;  // owned by the call; valid until done() runs
  v1::RegisterResponse* response = nullptr;      // owned by the call
  std::function<void(const grpc::Status&)> done; // answers the call; runs exactly once
  grpc::CallbackServerContext* context = nullptr;
  Clock::time_point t_arrive, t_prepare_start, t_decoded, t_prepared, t_batch_start;
  std::string id;
  std::shared_ptr<const engines::Engine> engine;
  std::string engine_name;
  data::RegistrationInput input;
  bool depth_from_cache = false;
  bool admitted = false;  // counted in the queue depth
  bool answered = false;  // done() has run
  std::string prior_key;  // content key of an inline prior, once computed
  std::string caller = kAnonymousCaller;  // the token's name (TokenTable), never the token
  bool caller_counted = false;            // counted in the caller's in-flight bound
};
using JobPtr = std::shared_ptr<Job>;

class WorkerPool {
 public:
  explicit WorkerPool(int threads) {
    for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { run(); });
  }
  ~WorkerPool() { stop(); }
  void post(std::function<void()> task) {
    {
      std::lock_guard lock(mutex_);
      tasks_.push_back(std::move(task));
    }
    cv_.notify_one();
  }
  // Runs what is queued, then joins.
  void stop() {
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_)
      if (t.joinable()) t.join();
    threads_.clear();
  }

 private:
  void run() {
    for (;;) {
      std::function<void()> task;
      {
        std::unique_lock lock(mutex_);
        cv_.wait(lock, [&] { return stopping_ || !tasks_.empty(); });
        if (tasks_.empty()) return;
        task = std::move(tasks_.front());
        tasks_.pop_front();
      }
      task();
    }
  }
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> tasks_;
  std::vector<std::thread> threads_;
  bool stopping_ = false;
};

}  // namespace

// ================================================================================================ Impl

class Server::Impl {
 public:
  Impl(const ServerOptions& o, EngineMap engines, std::shared_ptr<Metrics> metrics)
      : options_(o), limits_(api::request_limits(o.protocol)), engines_(std::move(engines)), metrics_(std::move(metrics)), cache_(o.depth_cache_bytes) {
    metrics_->set_state_source([this] { return state(); });
  }
  ~Impl() {
    metrics_->set_state_source({});  // a scrape after this must not reach a dead server
    shutdown(std::chrono::milliseconds(0));
  }

  Status start();
  void shutdown(std::chrono::milliseconds drain_timeout);
  void wait() {
    std::unique_lock lock(shutdown_mutex_);
    shutdown_cv_.wait(lock, [&] { return shut_down_; });
  }

  StateSnapshot state() const {
    StateSnapshot s;
    s.queue_depth = static_cast<double>(queued_.load());
    s.inflight_requests = static_cast<double>(inflight_.load());
    {
      std::lock_guard lock(batch_mutex_);
      s.ready_requests = static_cast<double>(batch_queue_.size());
    }
    s.cache = cache_.stats();
    if (remote_) {
      const auto r = remote_->stats();
      s.remote_configured = true;
      s.remote_hits = r.hits;
      s.remote_misses = r.misses;
      s.remote_errors = r.errors;
      s.remote_up = r.up;
    }
    return s;
  }

  // --------------------------------------------------------------------------------------- pipeline
  // Entry point of every Register / RegisterStream request; never blocks.
  void submit(JobPtr job) {
    job->t_arrive = Clock::now();
    ++inflight_;
    const std::string& rid = job->request->request_id();
    const bool id_ok = rid.size() <= limits_.max_request_id_chars;
    job->id = rid.empty() || !id_ok ? "req-" + std::to_string(++anonymous_ids_) : rid;
    if (!id_ok) return finish(job, to_grpc(api::check_length(rid, limits_.max_request_id_chars, "request_id").error()));
    if (options_.max_inflight_per_caller > 0) {
      if (!acquire_caller(job->caller))
        return finish(job, {grpc::StatusCode::RESOURCE_EXHAUSTED,
                            "caller " + job->caller + " has " + std::to_string(options_.max_inflight_per_caller) +
                                " requests in flight already (server --max-inflight-per-caller)"});
      job->caller_counted = true;
    }
    if (draining_.load()) return finish(job, {grpc::StatusCode::UNAVAILABLE, "the server is shutting down"});
    // Admission: a full queue is answered at once (Triton: "Exceeds maximum queue size").
    if (queued_.fetch_add(1) >= options_.max_queue) {
      --queued_;
      return finish(job, {grpc::StatusCode::UNAVAILABLE, "queue full: " + std::to_string(options_.max_queue) +
                                                             " requests are waiting (server --max-queue)"});
    }
    job->admitted = true;
    if (auto refused = refuse_by_deadline(*job)) return finish(job, *refused);
    // Requests already at the protocol's sizes (raw image at the input size, exactly num_points points, a
    // cached prior) need only copying and checks, a fraction of a millisecond: done here, saving two thread
    // hand-offs. Anything that decodes a PNG/JPEG or a prior, resizes or voxelises goes to the workers.
    if (is_light(*job))
      prepare(job);
    else
      prepare_pool_->post([this, job] { prepare(job); });
  }

  // Light = nothing to decode or resize and the prior (if any) already in the cache, so nothing can wait on a
  // load either. Computes the inline prior's content key once (kept in the job).
  bool is_light(Job& job) const {
    const v1::RegisterRequest& r = *job.request;
    const auto& s = options_.protocol;
    if (!r.image().has_raw() || static_cast<int>(r.image().raw().width()) != s.crop_width ||
        static_cast<int>(r.image().raw().height()) != s.crop_height)
      return false;
    const size_t per_point = r.cloud().layout() == v1::POINT_LAYOUT_XYZI ? 16 : 12;
    if (r.cloud().data().size() != static_cast<size_t>(s.num_points) * per_point) return false;
    if (r.depth_case() == v1::RegisterRequest::kDepthPrior) {
      const auto& d = r.depth_prior().depth_m();
      if (!d.has_raw() || static_cast<int>(d.raw().width()) != s.crop_width ||
          static_cast<int>(d.raw().height()) != s.crop_height || !r.depth_prior().confidence().has_raw())
        return false;
      job.prior_key = api::content_key(r.depth_prior());
      return cache_.contains(job.prior_key);
    }
    return r.depth_case() != v1::RegisterRequest::kDepthKey || cache_.contains(r.depth_key());
  }

  Status put_depth_prior(const v1::PutDepthPriorRequest& req, v1::PutDepthPriorResponse* resp);

  // Admission by deadline (admission.hpp): UNAVAILABLE at once when the queue ahead of the request is
  // predicted to take longer than its deadline leaves.
  std::optional<grpc::Status> refuse_by_deadline(const Job& job) const {
    if (!options_.admit_by_deadline || job.context == nullptr) return std::nullopt;
    const size_t ahead = static_cast<size_t>(std::max(0, queued_.load() - 1));
    if (ahead == 0) return std::nullopt;
    const auto wait_s = wait_.predicted_s(ahead, options_.lanes);
    if (!wait_s) return std::nullopt;
    const double left_s =
        std::chrono::duration<double>(job.context->deadline() - std::chrono::system_clock::now()).count();
    if (left_s >= *wait_s) return std::nullopt;
    char text[200];
    std::snprintf(text, sizeof text,
                  "the queue predicts %.0f ms (%zu requests ahead at %.1f ms each on %d lanes), more than the %.0f "
                  "ms left of the deadline",
                  *wait_s * 1e3, ahead, *wait_.per_request_s() * 1e3, options_.lanes, std::max(0.0, left_s) * 1e3);
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, text);
  }

  // The caller's name for a call's `authorization` metadata (kAnonymousCaller without --auth-tokens), or the
  // UNAUTHENTICATED status to answer.
  Result<std::string> authenticate(const grpc::CallbackServerContext& ctx) const {
    if (!auth_) return std::string(kAnonymousCaller);
    const auto table = auth_->table();
    const auto& md = ctx.client_metadata();
    const auto it = md.find("authorization");
    std::optional<std::string> name;
    if (it != md.end())
      if (auto token = bearer_token(std::string_view(it->second.data(), it->second.size())))
        name = table->lookup(*token);
    if (!name)
      return Error{ErrorCode::kInvalidArgument, it == md.end() ? "this server needs metadata 'authorization: Bearer TOKEN'"
                                                               : "the bearer token is not valid"};
    return *name;
  }
  Status reload_tokens() {
    if (!auth_) return invalid_argument("the server was started without --auth-tokens");
    return auth_->reload();
  }
  void begin_drain() {
    set_serving(false);
  }
  // The health of grpc.health.v1 on the main port and, with health_listen, on the plaintext probe port.
  void set_serving(bool serving) {
    if (grpc_server_) grpc_server_->GetHealthCheckService()->SetServingStatus(serving);
    if (health_server_) {
      health_server_->GetHealthCheckService()->SetServingStatus(serving);
      health_server_->GetHealthCheckService()->SetServingStatus("i2p.v1.Registration", serving);
    }
  }
  int health_port() const { return health_port_; }
  // Per-caller in-flight bound (max_inflight_per_caller > 0).
  bool acquire_caller(const std::string& caller) {
    std::lock_guard lock(caller_mutex_);
    int& n = caller_inflight_[caller];
    if (n >= options_.max_inflight_per_caller) return false;
    ++n;
    return true;
  }
  void release_caller(const std::string& caller) {
    std::lock_guard lock(caller_mutex_);
    --caller_inflight_[caller];
  }
  // Uploads share the admission bound and the drain with Register.
  std::optional<grpc::Status> admit_upload(const std::string& caller) {
    if (options_.max_inflight_per_caller > 0 && !acquire_caller(caller))
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          "caller " + caller + " has " + std::to_string(options_.max_inflight_per_caller) +
                              " requests in flight already (server --max-inflight-per-caller)");
    const auto refused = admit_upload_queue();
    if (refused && options_.max_inflight_per_caller > 0) release_caller(caller);
    return refused;
  }
  void upload_done(const std::string& caller) {
    if (options_.max_inflight_per_caller > 0) release_caller(caller);
  }
  std::optional<grpc::Status> admit_upload_queue() {
    if (draining_.load()) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
    if (queued_.fetch_add(1) >= options_.max_queue) {
      --queued_;
      return grpc::Status(grpc::StatusCode::UNAVAILABLE, "queue full: " + std::to_string(options_.max_queue) +
                                                             " requests are waiting (server --max-queue)");
    }
    return std::nullopt;
  }
  void upload_started() { --queued_; }
  void fill_info(v1::ServerInfo* info) const;
  Metrics& metrics() { return *metrics_; }
  WorkerPool& prepare_pool() { return *prepare_pool_; }
  int port() const { return port_; }
  const ServerOptions& options() const { return options_; }
  DepthCacheStats cache_stats() const { return cache_.stats(); }

 private:
  // Deadline or cancellation, checked before work starts on a request.
  std::optional<grpc::Status> expired(const Job& job) const {
    if (job.context == nullptr) return std::nullopt;
    // The deadline first: gRPC also marks a call whose deadline passed as cancelled.
    if (std::chrono::system_clock::now() >= job.context->deadline())
      return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "the deadline expired before the request was computed");
    if (job.context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "the call was cancelled");
    return std::nullopt;
  }

  void leave_queue(Job& job) {
    if (job.admitted) {
      job.admitted = false;
      --queued_;
    }
  }

  void finish(const JobPtr& job, const grpc::Status& status) {
    leave_queue(*job);
    const auto now = Clock::now();
    const double total_s = seconds(us_between(job->t_arrive, now));
    metrics_->request_done(job->method, api::status_code_name(status.error_code()), total_s, job->caller);
    if (job->caller_counted) {
      job->caller_counted = false;
      release_caller(job->caller);
    }
    if (status.ok()) {
      spdlog::debug("request {} of {}: OK in {:.1f} ms (batch {})", job->id, job->caller, total_s * 1e3,
                    job->response->batch_size());
    } else {
      spdlog::debug("request {} of {}: {} {}", job->id, job->caller, api::status_code_name(status.error_code()),
                    status.error_message());
    }
    --inflight_;
    job->answered = true;
    job->done(status);
  }

  Status decode(Job& job);
  Result<CachedPriorPtr> resolve_prior(Job& job, int image_width, int image_height);
  void prepare(const JobPtr& job);
  void prepare_unguarded(const JobPtr& job);
  void enqueue_batch(const JobPtr& job);
  void lane_loop();
  void run_batch(std::vector<JobPtr>& batch);
  Result<CachedPriorPtr> load_from_dir(const std::string& key) const;
  // Keys in the shared tier carry the format and the input geometry the prior was prepared for, so replicas
  // with other settings never take each other's entries.
  std::string remote_key(const std::string& key) const {
    const auto& s = options_.protocol;
    return "i2p:v1:" + std::to_string(s.crop_width) + "x" + std::to_string(s.crop_height) + ":" +
           std::to_string(s.image_scale) + ":" + key;
  }
  Status warm_up();

  ServerOptions options_;
  api::RequestLimits limits_;
  EngineMap engines_;
  std::shared_ptr<Metrics> metrics_;
  mutable DepthCache cache_;
  std::unique_ptr<RemoteStore> remote_;  // optional shared tier
  std::unique_ptr<Authenticator> auth_;  // with --auth-tokens
  WaitEstimator wait_;                   // per-request compute time, for admission by deadline
  std::mutex caller_mutex_;
  std::map<std::string, int> caller_inflight_;  // keys: names from the token file (bounded)
  std::unique_ptr<WorkerPool> prepare_pool_;
  std::vector<std::thread> lanes_;

  // The batch queue (prepared jobs waiting for a lane).
  mutable std::mutex batch_mutex_;
  std::condition_variable batch_cv_;
  std::deque<JobPtr> batch_queue_;
  bool lanes_stop_ = false;

  std::atomic<int> queued_{0};
  std::atomic<int> inflight_{0};
  std::atomic<std::uint64_t> anonymous_ids_{0};
  std::atomic<bool> draining_{false};

  std::unique_ptr<grpc::Service> service_;
  std::unique_ptr<grpc::Server> grpc_server_;
  int port_ = 0;
  std::unique_ptr<grpc::Server> health_server_;  // the plaintext probe port (health_listen)
  int health_port_ = 0;

  std::mutex shutdown_mutex_;
  std::condition_variable shutdown_cv_;
  bool shut_down_ = false, shutting_down_ = false;
};

// ----------------------------------------------------------------------------------------------- decode

Result<CachedPriorPtr> Server::Impl::load_from_dir(const std::string& key) const {
  if (options_.depth_dir.empty())
    return not_found("depth_key '" + key + "': not in the depth cache (upload it with PutDepthPrior; this server has no --depth-dir)");
  const auto depth = options_.depth_dir / (key + ".npy");
  const auto conf = options_.depth_dir / (key + ".confidence.npy");
  if (!std::filesystem::exists(depth))
    return not_found("depth_key '" + key + "': not in the depth cache and no " + depth.string());
  if (!std::filesystem::exists(conf))
    return not_found("depth_key '" + key + "': " + depth.string() + " exists but its confidence " + conf.string() +
                     " does not");
  auto prior = data::load_depth_prior_npy(depth, conf, options_.depth_dir_kind);
  if (!prior) return Error{prior.error().code, "depth_key '" + key + "': " + prior.error().message};
  return cached_prior(std::move(*prior), options_.protocol, "depth_key '" + key + "'");
}

Status Server::Impl::decode(Job& job) {
  const v1::RegisterRequest& r = *job.request;
  if (auto st = api::check_length(r.engine(), limits_.max_engine_name_chars, "engine"); !st) return st;
  job.engine_name = r.engine().empty() ? options_.default_engine : r.engine();
  auto eng = engines_.find(job.engine_name);
  if (eng == engines_.end()) {
    std::string known;
    for (const auto& [name, e] : engines_) known += (known.empty() ? "" : ", ") + name;
    return not_found("engine " + excerpt(job.engine_name) + ": unknown; this server runs " + known);
  }
  job.engine = eng->second;
  auto decoded = decode_request(r, options_.protocol, limits_);
  if (!decoded) return decoded.error();
  auto prior = resolve_prior(job, decoded->image.width, decoded->image.height);
  if (!prior) return prior.error();
  job.t_decoded = Clock::now();
  auto input = prepare_input(std::move(*decoded), prior->get(), options_.protocol, limits_, job.id);
  if (!input) return input.error();
  job.input = std::move(*input);
  job.t_prepared = Clock::now();
  return {};
}

Result<CachedPriorPtr> Server::Impl::resolve_prior(Job& job, int image_width, int image_height) {
  // Depth prior: inline (cached under its content hash) or by key (cache, then the shared tier, then
  // --depth-dir); none is a null pointer.
  const v1::RegisterRequest& r = *job.request;
  std::optional<DepthCache::Lookup> prior;
  std::string field;
  auto size_error = [&](const std::string& f, long w, long h) {
    return invalid_argument(f + ": the map is " + std::to_string(w) + "x" + std::to_string(h) + " but the image is " +
                            std::to_string(image_width) + "x" + std::to_string(image_height) +
                            " (they must be the same size)");
  };
  if (r.depth_case() == v1::RegisterRequest::kDepthPrior) {
    field = "depth_prior";  // the size check against this request's image follows the lookup
    if (const auto& d = r.depth_prior().depth_m();
        d.has_raw() && (static_cast<int>(d.raw().width()) != image_width ||
                        static_cast<int>(d.raw().height()) != image_height))
      return size_error(field, d.raw().width(), d.raw().height());
    const std::string key = job.prior_key.empty() ? api::content_key(r.depth_prior()) : job.prior_key;
    auto got = cache_.get_or_load(key, [&]() -> Result<CachedPriorPtr> {
      // Nothing request-specific here: concurrent requests with the same map share this load (and its error).
      auto p = api::decode_depth_prior(r.depth_prior(), "depth_prior");
      if (!p) return p.error();
      return cached_prior(std::move(*p), options_.protocol, "depth_prior");
    });
    if (!got) return got.error();
    prior = *got;
  } else if (r.depth_case() == v1::RegisterRequest::kDepthKey) {
    if (auto st = check_key(r.depth_key(), "depth_key", limits_); !st) return st.error();
    field = "depth_key '" + r.depth_key() + "'";
    bool shared_hit = false;
    auto got = cache_.get_or_load(r.depth_key(), [&]() -> Result<CachedPriorPtr> {
      // Local miss: the shared tier (another replica may have received the map), then the depth folder.
      if (remote_)
        if (auto shared = remote_->get(remote_key(r.depth_key()));
            shared && (*shared)->prior.width() == options_.protocol.crop_width &&
            (*shared)->prior.height() == options_.protocol.crop_height) {
          shared_hit = true;
          return *shared;
        }
      auto loaded = load_from_dir(r.depth_key());
      if (loaded && remote_) remote_->put(remote_key(r.depth_key()), **loaded);
      return loaded;
    });
    if (!got) return got.error();
    prior = *got;
    prior->hit = prior->hit || shared_hit;  // found decoded in the cache's shared tier: a cache hit as well
  }
  if (!prior) return CachedPriorPtr{};
  const CachedPrior& e = *prior->entry;
  if (e.source_width != image_width || e.source_height != image_height)
    return size_error(field, e.source_width, e.source_height);
  job.depth_from_cache = prior->hit;
  return prior->entry;
}

void Server::Impl::prepare(const JobPtr& job) {
  try {
    prepare_unguarded(job);
  } catch (const std::exception& e) {
    // Only reachable before the job was handed on (enqueue_batch is the last step and does not throw
    // after the push): answer it here.
    finish(job, grpc::Status(grpc::StatusCode::INTERNAL, std::string("preparing the request failed: ") + e.what()));
  }
}

void Server::Impl::prepare_unguarded(const JobPtr& job) {
  job->t_prepare_start = Clock::now();
  if (auto st = expired(*job)) return finish(job, *st);
  Status st;
  try {
    st = decode(*job);
  } catch (const std::exception& e) {
    st = Error{ErrorCode::kInternal, std::string("preparing the request failed: ") + e.what()};
  }
  if (!st) return finish(job, to_grpc(st.error()));
  metrics_->stage_time(Stage::kDecode, seconds(us_between(job->t_prepare_start, job->t_decoded)));
  metrics_->stage_time(Stage::kPrepare, seconds(us_between(job->t_decoded, job->t_prepared)));
  enqueue_batch(job);
}

// ----------------------------------------------------------------------------------------------- batcher

void Server::Impl::enqueue_batch(const JobPtr& job) {
  {
    std::lock_guard lock(batch_mutex_);
    batch_queue_.push_back(job);
  }
  batch_cv_.notify_one();
}

// Dynamic batching: a free lane takes the oldest prepared request and waits until max_batch requests for the
// same engine are queued or the oldest has waited max_queue_delay_us, whichever is first. While every lane is
// busy the queue simply grows, so the next free lane takes a full batch at once (the Triton #3624 lesson).
void Server::Impl::lane_loop() {
  const auto max_delay = std::chrono::microseconds(options_.max_queue_delay_us);
  const size_t max_batch = static_cast<size_t>(options_.max_batch);
  for (;;) {
    std::vector<JobPtr> batch, dropped;
    std::vector<grpc::Status> dropped_status;
    bool leftovers = false;
    {
      std::unique_lock lock(batch_mutex_);
      batch_cv_.wait(lock, [&] { return lanes_stop_ || !batch_queue_.empty(); });
      if (batch_queue_.empty()) return;  // stopping and nothing left
      auto same_engine = [&] {
        size_t n = 0;
        for (const auto& j : batch_queue_) n += j->engine == batch_queue_.front()->engine;
        return n;
      };
      const auto flush_at = batch_queue_.front()->t_prepared + max_delay;
      while (!lanes_stop_ && !batch_queue_.empty() && same_engine() < max_batch && Clock::now() < flush_at)
        batch_cv_.wait_until(lock, flush_at);
      if (batch_queue_.empty()) continue;  // another lane took them
      const auto engine = batch_queue_.front()->engine;
      for (auto it = batch_queue_.begin(); it != batch_queue_.end() && batch.size() < max_batch;) {
        if ((*it)->engine != engine) {
          ++it;
          continue;
        }
        if (auto st = expired(**it)) {
          dropped.push_back(*it);
          dropped_status.push_back(*st);
        } else {
          batch.push_back(*it);
        }
        it = batch_queue_.erase(it);
      }
      leftovers = !batch_queue_.empty();
    }
    if (leftovers) batch_cv_.notify_one();  // requests for another engine, or beyond max_batch: another lane
    for (size_t i = 0; i < dropped.size(); ++i) finish(dropped[i], dropped_status[i]);
    if (batch.empty()) continue;
    try {
      run_batch(batch);
    } catch (const std::exception& e) {
      // run_batch answers each job as it goes; answer whichever it had not reached.
      for (auto& j : batch)
        if (!j->answered) finish(j, grpc::Status(grpc::StatusCode::INTERNAL, std::string("the batch failed: ") + e.what()));
    }
  }
}

void Server::Impl::run_batch(std::vector<JobPtr>& batch) {
  const auto t0 = Clock::now();
  for (auto& j : batch) {
    j->t_batch_start = t0;
    leave_queue(*j);
    metrics_->queue_time(seconds(us_between(j->t_arrive, j->t_prepare_start) + us_between(j->t_prepared, t0)));
  }
  metrics_->batch(batch.size());
  std::vector<const data::RegistrationInput*> inputs;
  for (auto& j : batch) inputs.push_back(&j->input);
  std::vector<engines::RegistrationResult> results;
  try {
    results = batch.front()->engine->register_batch(inputs);
  } catch (const std::exception& e) {
    results.assign(batch.size(), {});
    for (auto& r : results) r.status = Error{ErrorCode::kInternal, std::string("the engine failed: ") + e.what()};
  }
  if (results.size() != batch.size()) {
    results.assign(batch.size(), {});
    for (auto& r : results) r.status = Error{ErrorCode::kInternal, "the engine returned the wrong number of results"};
  }
  const auto t1 = Clock::now();
  const std::int64_t compute_us = us_between(t0, t1);
  wait_.observe(seconds(compute_us), batch.size());
  for (size_t i = 0; i < batch.size(); ++i) {
    Job& j = *batch[i];
    metrics_->stage_time(Stage::kCompute, seconds(compute_us));
    const auto& r = results[i];
    if (!r.status) {
      finish(batch[i], to_grpc(r.status.error()));
      continue;
    }
    auto* out = j.response;
    out->set_request_id(j.id);
    api::to_proto(r.T_cam_cloud, out->mutable_t_cam_cloud());
    out->set_fitness(r.fitness);
    out->set_confident(r.confident);
    if (r.agreement) out->set_agreement(*r.agreement);
    std::optional<double> pixel_noise;
    out->clear_diagnostics();
    for (const auto& [name, value] : r.diagnostics) {
      (*out->mutable_diagnostics())[name] = value;
      if (name == engines::kDiagnosticPriorPixelNoise) pixel_noise = value;
    }
    metrics_->result(j.engine_name, r.confident, r.agreement, pixel_noise);
    out->set_iterations(r.iterations);
    out->set_engine(j.engine_name);
    out->set_batch_size(static_cast<std::uint32_t>(batch.size()));
    out->set_depth_from_cache(j.depth_from_cache);
    const auto t2 = Clock::now();
    auto* t = out->mutable_timings();
    t->set_queue_us(us_between(j.t_arrive, j.t_prepare_start) + us_between(j.t_prepared, j.t_batch_start));
    t->set_decode_us(us_between(j.t_prepare_start, j.t_decoded));
    t->set_prepare_us(us_between(j.t_decoded, j.t_prepared));
    t->set_compute_us(compute_us);
    t->set_postprocess_us(us_between(t1, t2));
    t->set_total_us(us_between(j.t_arrive, t2));
    metrics_->stage_time(Stage::kPostprocess, seconds(us_between(t1, t2)));
    finish(batch[i], grpc::Status::OK);
  }
}

// ----------------------------------------------------------------------------------------------- other calls

Status Server::Impl::put_depth_prior(const v1::PutDepthPriorRequest& req, v1::PutDepthPriorResponse* resp) {
  if (!req.has_prior()) return invalid_argument("prior: missing");
  std::string key = req.key();
  if (key.empty()) {
    key = api::content_key(req.prior());
  } else if (auto st = check_key(key, "key", limits_); !st) {
    return st;
  } else if (key.rfind("h:", 0) == 0) {
    return invalid_argument("key " + excerpt(key) + ": keys starting with 'h:' are the server's content hashes (leave key "
                            "empty to get one)");
  }
  auto p = api::decode_depth_prior(req.prior(), "prior");
  if (!p) return p.error();
  auto cached = cached_prior(std::move(*p), options_.protocol, "prior");
  if (!cached) return cached.error();
  const CachedPriorPtr& e = *cached;
  const size_t bytes = e->bytes();
  if (!cache_.put(key, e))
    return Error{ErrorCode::kInvalidArgument, "prior: " + std::to_string(bytes) + " bytes exceed the whole depth cache (" +
                                                  std::to_string(cache_.capacity_bytes()) + " bytes, --depth-cache-mb)"};
  if (remote_) remote_->put(remote_key(key), *e);  // write-through: other replicas find it (a failure only logs)
  resp->set_key(key);
  resp->set_width(static_cast<std::uint32_t>(e->source_width));
  resp->set_height(static_cast<std::uint32_t>(e->source_height));
  resp->set_cached_bytes(bytes);
  spdlog::debug("depth prior '{}' stored ({}x{}, {} bytes)", key, e->source_width, e->source_height, bytes);
  return {};
}

void Server::Impl::fill_info(v1::ServerInfo* info) const {
  info->set_default_engine(options_.default_engine);
  for (const auto& [name, e] : engines_) info->add_engines(name);
  info->set_checkpoint(options_.checkpoint);
  info->set_version(build_version());
  info->set_device(options_.device);
  info->set_max_batch(static_cast<std::uint32_t>(options_.max_batch));
  info->set_max_queue_delay_us(static_cast<std::uint64_t>(options_.max_queue_delay_us));
  info->set_max_queue(static_cast<std::uint32_t>(options_.max_queue));
  info->set_lanes(static_cast<std::uint32_t>(options_.lanes));
  info->set_prepare_workers(static_cast<std::uint32_t>(options_.prepare_workers));
  info->set_max_message_bytes(options_.max_message_bytes);
  info->set_depth_cache_capacity_bytes(options_.depth_cache_bytes);
  info->set_depth_dir(options_.depth_dir.string());
  info->set_input_width(static_cast<std::uint32_t>(options_.protocol.crop_width));
  info->set_input_height(static_cast<std::uint32_t>(options_.protocol.crop_height));
  info->set_image_scale(options_.protocol.image_scale);
  info->set_num_points(static_cast<std::uint32_t>(options_.protocol.num_points));
  info->set_voxel_m(options_.protocol.voxel_m);
  api::to_proto(limits_, info->mutable_limits());
  auto* sec = info->mutable_security();
  sec->set_tls(!options_.tls_cert.empty());
  sec->set_client_certificates(!options_.tls_client_ca.empty());
  sec->set_tokens(auth_ != nullptr);
  sec->set_token_names(auth_ ? static_cast<std::uint32_t>(auth_->table()->size()) : 0);
  sec->set_max_inflight_per_caller(static_cast<std::uint32_t>(options_.max_inflight_per_caller));
  info->set_drain_grace_s(options_.drain_grace_s);
}

// ================================================================================================ gRPC

namespace {

// Bidirectional stream: each request read is submitted at once (several may be in flight); responses are
// written one at a time in completion order. At most `limit` requests of one stream are unanswered or unwritten;
// beyond that the next read waits (backpressure on a client that sends faster than it reads). The stream
// finishes when the client has half-closed and every request has been answered (or when the client goes away).
class StreamReactor final : public grpc::ServerBidiReactor<v1::RegisterRequest, v1::RegisterResponse> {
 public:
  StreamReactor(grpc::CallbackServerContext* ctx, std::function<void(JobPtr)> submit, size_t limit, std::string caller)
      : ctx_(ctx), submit_(std::move(submit)), limit_(limit), caller_(std::move(caller)) {
    StartRead(&incoming_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      std::unique_lock lock(mutex_);
      reads_done_ = true;
      maybe_finish(lock);
      return;
    }
    auto request = std::make_shared<v1::RegisterRequest>(std::move(incoming_));
    incoming_.Clear();
    auto response = std::make_shared<v1::RegisterResponse>();
    {
      std::lock_guard lock(mutex_);
      ++outstanding_;
    }
    auto job = std::make_shared<Job>();
    job->method = "RegisterStream";
    job->request = request.get();
    job->response = response.get();
    job->context = ctx_;
    job->caller = caller_;
    job->done = [this, job_id = std::weak_ptr<Job>(job), request, response](const grpc::Status& st) {
      if (!st.ok()) {
        const auto j = job_id.lock();
        response->Clear();
        response->set_request_id(j ? j->id : request->request_id().substr(0, 128));  // bounded like the id
        response->mutable_error()->set_code(static_cast<int>(st.error_code()));
        response->mutable_error()->set_message(st.error_message());
      }
      write(response);
    };
    submit_(job);
    {
      std::lock_guard lock(mutex_);
      if (outstanding_ + writes_.size() >= limit_) {
        read_paused_ = true;  // resumed by OnWriteDone
        return;
      }
    }
    StartRead(&incoming_);
  }

  void OnWriteDone(bool ok) override {
    std::unique_lock lock(mutex_);
    writes_.pop_front();
    if (!ok) broken_ = true;  // the client is gone: drop what is left, still finish cleanly
    if (broken_) writes_.clear();
    std::shared_ptr<v1::RegisterResponse> next;
    if (!writes_.empty())
      next = writes_.front();
    else
      writing_ = false;
    const bool resume = take_resume_locked();
    lock.unlock();
    if (resume) StartRead(&incoming_);
    if (next) {
      StartWrite(next.get());
      return;
    }
    lock.lock();
    maybe_finish(lock);
  }

  void OnDone() override { delete this; }
  void OnCancel() override {}

 private:
  void write(std::shared_ptr<v1::RegisterResponse> response) {
    std::unique_lock lock(mutex_);
    --outstanding_;
    if (broken_) {
      if (take_resume_locked()) {
        lock.unlock();
        StartRead(&incoming_);
        lock.lock();
      }
      maybe_finish(lock);
      return;
    }
    writes_.push_back(std::move(response));
    if (writing_) return;
    writing_ = true;
    auto next = writes_.front();
    lock.unlock();
    StartWrite(next.get());
  }

  // Precondition: lock held. True (and no longer paused) when a paused read may start again.
  bool take_resume_locked() {
    if (!read_paused_ || reads_done_ || outstanding_ + writes_.size() >= limit_) return false;
    read_paused_ = false;
    return true;
  }

  // Precondition: lock held. Finishes once reads are done and nothing is outstanding or being written.
  void maybe_finish(std::unique_lock<std::mutex>& lock) {
    if (!reads_done_ || outstanding_ > 0 || writing_ || finished_) return;
    finished_ = true;
    lock.unlock();
    Finish(grpc::Status::OK);
  }

  grpc::CallbackServerContext* ctx_;
  std::function<void(JobPtr)> submit_;
  const size_t limit_;
  const std::string caller_;
  v1::RegisterRequest incoming_;
  std::mutex mutex_;
  std::deque<std::shared_ptr<v1::RegisterResponse>> writes_;
  size_t outstanding_ = 0;
  bool reads_done_ = false, writing_ = false, finished_ = false, broken_ = false, read_paused_ = false;
};

// A stream refused before its first read (its caller's token): finished at once with that status.
class RefusedStream final : public grpc::ServerBidiReactor<v1::RegisterRequest, v1::RegisterResponse> {
 public:
  explicit RefusedStream(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

class RegistrationService final : public v1::Registration::CallbackService {
 public:
  explicit RegistrationService(Server::Impl& impl, std::function<void(JobPtr)> submit)
      : impl_(impl), submit_(std::move(submit)) {}

  grpc::ServerUnaryReactor* Register(grpc::CallbackServerContext* ctx, const v1::RegisterRequest* request,
                                     v1::RegisterResponse* response) override {
    auto* reactor = ctx->DefaultReactor();
    auto caller = authenticated(*ctx, "Register");
    if (!caller) {
      reactor->Finish(unauthenticated(caller.error()));
      return reactor;
    }
    auto job = std::make_shared<Job>();
    job->method = "Register";
    job->request = request;
    job->response = response;
    job->context = ctx;
    job->caller = std::move(*caller);
    job->done = [reactor](const grpc::Status& st) { reactor->Finish(st); };
    submit_(job);
    return reactor;
  }

  grpc::ServerBidiReactor<v1::RegisterRequest, v1::RegisterResponse>* RegisterStream(
      grpc::CallbackServerContext* ctx) override {
    auto caller = authenticated(*ctx, "RegisterStream");
    if (!caller) return new RefusedStream(unauthenticated(caller.error()));
    return new StreamReactor(ctx, submit_, std::max<size_t>(4, 2 * static_cast<size_t>(impl_.options().max_batch)),
                             std::move(*caller));
  }

  grpc::ServerUnaryReactor* PutDepthPrior(grpc::CallbackServerContext* ctx, const v1::PutDepthPriorRequest* request,
                                          v1::PutDepthPriorResponse* response) override {
    auto* reactor = ctx->DefaultReactor();
    const auto t0 = Clock::now();
    auto caller = authenticated(*ctx, "PutDepthPrior");
    if (!caller) {
      reactor->Finish(unauthenticated(caller.error()));
      return reactor;
    }
    if (auto refused = impl_.admit_upload(*caller)) {
      impl_.metrics().request_done("PutDepthPrior", api::status_code_name(refused->error_code()), 0, *caller);
      reactor->Finish(*refused);
      return reactor;
    }
    // Decoding and resizing take milliseconds: off the gRPC thread (and counted in the queue until started).
    impl_.prepare_pool().post([this, reactor, request, response, t0, name = *caller] {
      impl_.upload_started();
      Status st;
      try {
        st = impl_.put_depth_prior(*request, response);
      } catch (const std::exception& e) {
        st = Error{ErrorCode::kInternal, e.what()};
      }
      const grpc::Status g = st ? grpc::Status::OK : to_grpc(st.error());
      impl_.metrics().request_done("PutDepthPrior", api::status_code_name(g.error_code()),
                                   seconds(us_between(t0, Clock::now())), name);
      impl_.upload_done(name);
      reactor->Finish(g);
    });
    return reactor;
  }

  grpc::ServerUnaryReactor* GetServerInfo(grpc::CallbackServerContext* ctx, const v1::GetServerInfoRequest*,
                                          v1::ServerInfo* info) override {
    const auto t0 = Clock::now();
    auto* reactor = ctx->DefaultReactor();
    auto caller = authenticated(*ctx, "GetServerInfo");
    if (!caller) {
      reactor->Finish(unauthenticated(caller.error()));
      return reactor;
    }
    impl_.fill_info(info);
    impl_.metrics().request_done("GetServerInfo", "OK", seconds(us_between(t0, Clock::now())), *caller);
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }

 private:
  // The caller's name, or the refusal (counted under caller "unauthenticated" and logged without the token).
  Result<std::string> authenticated(const grpc::CallbackServerContext& ctx, const char* method) {
    auto caller = impl_.authenticate(ctx);
    if (!caller) {
      impl_.metrics().request_done(method, "UNAUTHENTICATED", 0, kUnauthenticatedCaller);
      spdlog::debug("{} from {}: UNAUTHENTICATED ({})", method, excerpt(ctx.peer(), 80), caller.error().message);
    }
    return caller;
  }
  static grpc::Status unauthenticated(const Error& e) { return {grpc::StatusCode::UNAUTHENTICATED, e.message}; }

  Server::Impl& impl_;
  std::function<void(JobPtr)> submit_;
};

}  // namespace

Status Server::Impl::warm_up() {
  // One input of the protocol's size: a textured image, a plane 10 m ahead as prior, a cloud on that plane.
  const auto& s = options_.protocol;
  data::RegistrationInput in;
  in.id = "warm-up";
  in.image.width = s.crop_width;
  in.image.height = s.crop_height;
  in.image.rgb.resize(static_cast<size_t>(s.crop_width) * s.crop_height * 3);
  for (size_t i = 0; i < in.image.rgb.size(); ++i) in.image.rgb[i] = static_cast<std::uint8_t>((i * 37) % 251);
  in.camera = {360.0, 360.0, s.crop_width / 2.0, s.crop_height / 2.0, s.crop_width, s.crop_height};
  in.prior.depth_m = data::GridF(s.crop_width, s.crop_height, 10.0f);
  in.prior.confidence = data::GridF(s.crop_width, s.crop_height, 1.0f);
  data::Rng rng(1);
  in.cloud.xyz_m.resize(3, s.num_points);
  for (int i = 0; i < s.num_points; ++i)
    in.cloud.xyz_m.col(i) << static_cast<float>(rng.uniform(-20, 20)), static_cast<float>(rng.uniform(-2, 2)),
        static_cast<float>(rng.uniform(1, 40));
  for (const auto& [name, engine] : engines_) {
    // Every batch size the default engine will see matters for engines that specialise per size; CPU engines
    // need one run per size at most.
    const std::vector<int> sizes = name == options_.default_engine && options_.max_batch > 1
                                       ? std::vector<int>{1, options_.max_batch}
                                       : std::vector<int>{1};
    for (int n : sizes) {
      const auto t0 = Clock::now();
      std::vector<const data::RegistrationInput*> batch(static_cast<size_t>(n), &in);
      try {
        (void)engine->register_batch(batch);
      } catch (const std::exception& e) {
        return Error{ErrorCode::kInternal, "warm-up of engine '" + name + "' failed: " + e.what()};
      }
      spdlog::info("warm-up: engine {} batch {} in {:.1f} ms", name, n, static_cast<double>(us_between(t0, Clock::now())) / 1e3);
    }
  }
  return {};
}

Status Server::Impl::start() {
  if (auto st = options_.validate(); !st) return st;
  if (!engines_.count(options_.default_engine)) return not_found("engine '" + options_.default_engine + "': not loaded");
  if (!options_.depth_cache_remote.empty()) {
    auto r = make_redis_store(options_.depth_cache_remote, options_.remote_timeout, options_.remote_backoff,
                              options_.remote_ttl);
    if (!r) return r.error();
    remote_ = std::move(*r);
  }
  if (!options_.auth_tokens.empty()) {
    auth_ = std::make_unique<Authenticator>(options_.auth_tokens);
    if (auto st = auth_->reload(); !st) return st;
  }
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (!options_.tls_cert.empty()) {
    auto cert = read_pem(options_.tls_cert, "--tls-cert");
    if (!cert) return cert.error();
    auto key = read_pem(options_.tls_key, "--tls-key");
    if (!key) return key.error();
    grpc::SslServerCredentialsOptions tls(options_.tls_client_ca.empty()
                                              ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                              : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    if (!options_.tls_client_ca.empty()) {
      auto ca = read_pem(options_.tls_client_ca, "--tls-client-ca");
      if (!ca) return ca.error();
      tls.pem_root_certs = *ca;
    }
    tls.pem_key_cert_pairs.push_back({*key, *cert});
    credentials = grpc::SslServerCredentials(tls);
  }
  prepare_pool_ = std::make_unique<WorkerPool>(options_.prepare_workers);
  for (int i = 0; i < options_.lanes; ++i) lanes_.emplace_back([this] { lane_loop(); });

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  service_ = std::make_unique<RegistrationService>(*this, [this](JobPtr j) { submit(std::move(j)); });
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options_.listen, credentials, &port_);
  builder.SetMaxReceiveMessageSize(static_cast<int>(options_.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(options_.max_message_bytes));
  builder.RegisterService(service_.get());
  grpc_server_ = builder.BuildAndStart();
  if (!grpc_server_ || port_ == 0) {
    prepare_pool_->stop();
    {
      std::lock_guard lock(batch_mutex_);
      lanes_stop_ = true;
    }
    batch_cv_.notify_all();
    for (auto& t : lanes_) t.join();
    lanes_.clear();
    return Error{ErrorCode::kIoError, "could not listen on " + options_.listen +
                                          (options_.tls_cert.empty() ? "" : " (or the TLS certificate and key do not match)")};
  }
  set_serving(false);
  if (!options_.health_listen.empty()) {
    // A server of gRPC's default health service alone (and reflection, which every server here has).
    grpc::ServerBuilder hb;
    hb.AddListeningPort(options_.health_listen, grpc::InsecureServerCredentials(), &health_port_);
    health_server_ = hb.BuildAndStart();
    if (!health_server_ || health_port_ == 0)
      return Error{ErrorCode::kIoError, "could not listen on --health-listen " + options_.health_listen};
  }
  set_serving(false);  // the probe port too, until warmed up
  if (options_.warm_up)
    if (auto st = warm_up(); !st) return st;
  set_serving(true);
  return {};
}

void Server::Impl::shutdown(std::chrono::milliseconds drain_timeout) {
  {
    std::unique_lock lock(shutdown_mutex_);
    if (shutting_down_) {  // another caller is draining: wait for it to finish
      shutdown_cv_.wait(lock, [&] { return shut_down_; });
      return;
    }
    shutting_down_ = true;
  }
  draining_ = true;  // frames arriving on open streams from now on are answered UNAVAILABLE
  if (grpc_server_) {
    set_serving(false);
    // Stops accepting calls, waits for the pending ones until the deadline, then cancels the rest (queued
    // requests see the cancellation at the batcher and are answered CANCELLED). Returns when all are answered.
    grpc_server_->Shutdown(std::chrono::system_clock::now() + drain_timeout);
  }
  if (prepare_pool_) prepare_pool_->stop();
  {
    std::lock_guard lock(batch_mutex_);
    lanes_stop_ = true;
  }
  batch_cv_.notify_all();
  for (auto& t : lanes_) t.join();
  lanes_.clear();
  if (grpc_server_) grpc_server_->Wait();
  if (health_server_) {
    health_server_->Shutdown(std::chrono::system_clock::now());
    health_server_->Wait();
  }
  {
    std::lock_guard lock(shutdown_mutex_);
    shut_down_ = true;
  }
  shutdown_cv_.notify_all();
}

// ================================================================================================ Server

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() = default;

Result<std::unique_ptr<Server>> Server::start(const ServerOptions& options, EngineMap engines,
                                              std::shared_ptr<Metrics> metrics) {
  auto impl = std::make_unique<Impl>(options, std::move(engines), metrics ? metrics : std::make_shared<Metrics>());
  if (auto st = impl->start(); !st) return st.error();
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

int Server::port() const { return impl_->port(); }
int Server::health_port() const { return impl_->health_port(); }
const ServerOptions& Server::options() const { return impl_->options(); }
DepthCacheStats Server::cache_stats() const { return impl_->cache_stats(); }
StateSnapshot Server::state() const { return impl_->state(); }
void Server::shutdown(std::chrono::milliseconds drain_timeout) { impl_->shutdown(drain_timeout); }
void Server::begin_drain() { impl_->begin_drain(); }
Status Server::reload_tokens() { return impl_->reload_tokens(); }
void Server::wait() { impl_->wait(); }

}  // namespace i2p::service
