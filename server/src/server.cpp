// The pipeline behind the gRPC front end (grpc_frontend.cpp): admission, request preparation, the depth
// prior, the batcher and the execution lanes, and the answers. No gRPC types here.
#include "i2p/service/server.hpp"

#include <spdlog/spdlog.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>

#include "grpc_frontend.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/api/limits.hpp"
#include "i2p/common/text.hpp"
#include "i2p/data/random.hpp"
#include "i2p/service/admission.hpp"
#include "i2p/service/prior_resolver.hpp"
#include "i2p/service/request_prep.hpp"
#include "i2p/service/response.hpp"
#include "pipeline.hpp"
#include "worker_pool.hpp"

#ifndef I2P_VERSION
#define I2P_VERSION "0.0.0"
#endif

namespace i2p::service {

std::string build_version() { return I2P_VERSION; }

namespace {

std::int64_t us_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration_cast<std::chrono::microseconds>(b - a).count();
}
double seconds(std::int64_t us) { return static_cast<double>(us) * 1e-6; }
std::string code_name(const Status& st) {
  return st ? "OK" : api::status_code_name(api::grpc_code(st.error().code));
}

PriorSources prior_sources(const ServerOptions& o, const api::RequestLimits& limits) {
  return {o.protocol, limits, o.depth_cache_bytes, o.depth_dir, o.depth_dir_kind};
}

}  // namespace

// ================================================================================================ Impl

class Server::Impl final : public Pipeline {
 public:
  Impl(const ServerOptions& o, EngineMap engines, std::shared_ptr<Metrics> metrics)
      : options_(o),
        limits_(api::request_limits(o.protocol)),
        engines_(std::move(engines)),
        metrics_(std::move(metrics)),
        queue_(o.max_queue),
        callers_(o.max_inflight_per_caller),
        batcher_(BatcherOptions{static_cast<size_t>(std::max(1, o.max_batch)),
                                std::chrono::microseconds(o.max_queue_delay_us)}) {
    metrics_->set_state_source([this] { return state(); });
  }
  ~Impl() override {
    metrics_->set_state_source({});  // a scrape after this must not reach a dead server
    shutdown(std::chrono::milliseconds(0));
  }

  Status start();
  void shutdown(std::chrono::milliseconds drain_timeout);
  void wait() {
    std::unique_lock lock(shutdown_mutex_);
    shutdown_cv_.wait(lock, [&] { return shut_down_; });
  }
  StateSnapshot state() const;
  Status reload_tokens() {
    if (!auth_) return invalid_argument("the server was started without --auth-tokens");
    return auth_->reload();
  }
  void begin_drain() {
    if (frontend_) frontend_->set_serving(false);
  }
  int port() const { return frontend_ ? frontend_->port() : 0; }
  int health_port() const { return frontend_ ? frontend_->health_port() : 0; }
  const ServerOptions& options() const { return options_; }
  DepthCacheStats cache_stats() const { return priors_ ? priors_->cache_stats() : DepthCacheStats{}; }

  // ------------------------------------------------------------------------------------ Pipeline
  Result<std::string> authenticate(const std::string_view* authorization) const override;
  void submit(JobPtr job) override;
  void put_depth_prior(const v1::PutDepthPriorRequest* request, v1::PutDepthPriorResponse* response,
                       std::string caller, std::function<void(const Status&)> done) override;
  void fill_info(v1::ServerInfo* info) const override;
  void count(const char* method, const Status& status, double s, const std::string& caller) override {
    metrics_->request_done(method, code_name(status), s, caller);
  }
  std::size_t stream_window() const override {
    return std::max<size_t>(4, 2 * static_cast<size_t>(options_.max_batch));
  }

 private:
  bool is_light(Job& job) const;
  Status admit(Job& job);
  std::optional<Error> expired(const Job& job) const;
  void leave_queue(Job& job) {
    if (job.admitted) {
      job.admitted = false;
      queue_.leave();
    }
  }
  void finish(const JobPtr& job, const Status& status);
  Status decode(Job& job);
  void prepare(const JobPtr& job);
  void prepare_unguarded(const JobPtr& job);
  void lane_loop();
  void run_batch(std::vector<JobPtr>& batch);
  void answer(Job& job, const engines::RegistrationResult& result, std::size_t batch_size,
              Clock::time_point t1);
  Status warm_up();
  void stop_workers();

  ServerOptions options_;
  api::RequestLimits limits_;
  EngineMap engines_;
  std::shared_ptr<Metrics> metrics_;
  std::unique_ptr<PriorResolver> priors_;
  std::unique_ptr<Authenticator> auth_;  // with --auth-tokens
  QueueGate queue_;                      // admitted, not yet in a batch (uploads: not yet started)
  CallerGate callers_;
  WaitEstimator wait_;  // per-request compute time, for admission by deadline
  Batcher<JobPtr> batcher_;
  std::unique_ptr<WorkerPool> prepare_pool_;
  std::vector<std::thread> lanes_;
  std::unique_ptr<GrpcFrontend> frontend_;

  std::atomic<int> inflight_{0};
  std::atomic<std::uint64_t> anonymous_ids_{0};
  std::atomic<bool> draining_{false};

  std::mutex shutdown_mutex_;
  std::condition_variable shutdown_cv_;
  bool shut_down_ = false, shutting_down_ = false;
};

StateSnapshot Server::Impl::state() const {
  StateSnapshot s;
  s.queue_depth = static_cast<double>(queue_.depth());
  s.inflight_requests = static_cast<double>(inflight_.load());
  s.ready_requests = static_cast<double>(batcher_.size());
  s.cache = cache_stats();
  if (const auto r = priors_ ? priors_->remote_stats() : std::nullopt) {
    s.remote_configured = true;
    s.remote_hits = r->hits;
    s.remote_misses = r->misses;
    s.remote_errors = r->errors;
    s.remote_up = r->up;
  }
  return s;
}

Result<std::string> Server::Impl::authenticate(const std::string_view* authorization) const {
  if (!auth_) return std::string(kAnonymousCaller);
  std::optional<std::string> name;
  if (authorization)
    if (auto token = bearer_token(*authorization)) name = auth_->table()->lookup(*token);
  if (!name)
    return Error{ErrorCode::kUnauthenticated,
                 authorization ? "the bearer token is not valid"
                               : "this server needs metadata 'authorization: Bearer TOKEN'"};
  return *name;
}

// ----------------------------------------------------------------------------------------------- admission

// Entry point of every Register / RegisterStream request; never blocks.
void Server::Impl::submit(JobPtr job) {
  job->t_arrive = Clock::now();
  ++inflight_;
  const std::string& rid = job->request->request_id();
  const bool id_ok = rid.size() <= limits_.max_request_id_chars;
  job->id = rid.empty() || !id_ok ? "req-" + std::to_string(++anonymous_ids_) : rid;
  if (!id_ok) return finish(job, api::check_length(rid, limits_.max_request_id_chars, "request_id"));
  if (auto st = admit(*job); !st) return finish(job, st);
  // Requests already at the protocol's sizes (raw image at the input size, exactly num_points points, a
  // cached prior) need only copying and checks, a fraction of a millisecond: done here, saving two thread
  // hand-offs. Anything that decodes a PNG/JPEG or a prior, resizes or voxelises goes to the workers.
  if (is_light(*job))
    prepare(job);
  else
    prepare_pool_->post([this, job] { prepare(job); });
}

// The caller's bound, the drain, the queue's bound (Triton: "Exceeds maximum queue size"), then the deadline
// against the queue's predicted wait (admission.hpp).
Status Server::Impl::admit(Job& job) {
  if (auto st = callers_.acquire(job.caller); !st) return st;
  job.caller_counted = callers_.enabled();
  if (draining_.load()) return Error{ErrorCode::kUnavailable, "the server is shutting down"};
  if (auto st = queue_.enter(); !st) return st;
  job.admitted = true;
  if (!options_.admit_by_deadline || job.deadline == SteadyTime::max()) return {};
  const double left_s = std::chrono::duration<double>(job.deadline - Clock::now()).count();
  return admit_by_deadline(wait_, static_cast<size_t>(std::max(0, queue_.depth() - 1)), options_.lanes,
                           left_s);
}

// Light = nothing to decode or resize and the prior (if any) already in the cache, so nothing can wait on a
// load either. Computes the inline prior's content key once (kept in the job).
bool Server::Impl::is_light(Job& job) const {
  const v1::RegisterRequest& r = *job.request;
  const auto& s = options_.protocol;
  if (!r.image().has_raw() || !at_input_size(static_cast<int>(r.image().raw().width()),
                                             static_cast<int>(r.image().raw().height()), s))
    return false;
  const size_t per_point = r.cloud().layout() == v1::POINT_LAYOUT_XYZI ? 16 : 12;
  if (r.cloud().data().size() != static_cast<size_t>(s.num_points) * per_point) return false;
  return priors_->is_cached(r, &job.prior_key);
}

// Deadline or cancellation, checked before work starts on a request.
std::optional<Error> Server::Impl::expired(const Job& job) const {
  // The deadline first: gRPC also marks a call whose deadline passed as cancelled.
  if (Clock::now() >= job.deadline)
    return Error{ErrorCode::kDeadlineExceeded, "the deadline expired before the request was computed"};
  if (job.cancelled && job.cancelled()) return Error{ErrorCode::kCancelled, "the call was cancelled"};
  return std::nullopt;
}

void Server::Impl::finish(const JobPtr& job, const Status& status) {
  leave_queue(*job);
  const double total_s = seconds(us_between(job->t_arrive, Clock::now()));
  metrics_->request_done(job->method, code_name(status), total_s, job->caller);
  if (job->caller_counted) {
    job->caller_counted = false;
    callers_.release(job->caller);
  }
  if (status)
    spdlog::debug("request {} of {}: OK in {:.1f} ms (batch {})", job->id, job->caller, total_s * 1e3,
                  job->response->batch_size());
  else
    spdlog::debug("request {} of {}: {} {}", job->id, job->caller, code_name(status), status.error().message);
  --inflight_;
  job->answered = true;
  job->done(status);
}

// ----------------------------------------------------------------------------------------------- preparation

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
  auto prior = priors_->resolve(r, job.prior_key, decoded->image.width, decoded->image.height);
  if (!prior) return prior.error();
  job.depth_from_cache = prior->from_cache;
  job.t_decoded = Clock::now();
  auto input = prepare_input(std::move(*decoded), prior->entry, options_.protocol, limits_, job.id);
  if (!input) return input.error();
  job.input = std::move(*input);
  job.t_prepared = Clock::now();
  return {};
}

void Server::Impl::prepare(const JobPtr& job) {
  try {
    prepare_unguarded(job);
  } catch (const std::exception& e) {
    // Only reachable before the job was handed on (the batcher's push is the last step): answer it here.
    finish(job, Error{ErrorCode::kInternal, std::string("preparing the request failed: ") + e.what()});
  }
}

void Server::Impl::prepare_unguarded(const JobPtr& job) {
  job->t_prepare_start = Clock::now();
  if (auto e = expired(*job)) return finish(job, *e);
  Status st;
  try {
    st = decode(*job);
  } catch (const std::exception& e) {
    st = Error{ErrorCode::kInternal, std::string("preparing the request failed: ") + e.what()};
  }
  if (!st) return finish(job, st);
  metrics_->stage_time(Stage::kDecode, seconds(us_between(job->t_prepare_start, job->t_decoded)));
  metrics_->stage_time(Stage::kPrepare, seconds(us_between(job->t_decoded, job->t_prepared)));
  BatchTicket ticket{job->engine.get(), job->t_prepared, job->deadline, job->cancelled};
  batcher_.push(std::move(ticket), job);
}

// ----------------------------------------------------------------------------------------------- lanes

void Server::Impl::lane_loop() {
  while (auto d = batcher_.next()) {
    for (auto& [job, why] : d->dropped)
      finish(job, why == DropReason::kDeadline ? Error{ErrorCode::kDeadlineExceeded,
                                                       "the deadline expired before the request was computed"}
                                               : Error{ErrorCode::kCancelled, "the call was cancelled"});
    if (d->batch.empty()) continue;
    try {
      run_batch(d->batch);
    } catch (const std::exception& e) {
      // run_batch answers each job as it goes; answer whichever it had not reached.
      for (auto& j : d->batch)
        if (!j->answered)
          finish(j, Error{ErrorCode::kInternal, std::string("the batch failed: ") + e.what()});
    }
  }
}

void Server::Impl::run_batch(std::vector<JobPtr>& batch) {
  const auto t0 = Clock::now();
  for (auto& j : batch) {
    j->t_batch_start = t0;
    leave_queue(*j);
    metrics_->queue_time(
        seconds(us_between(j->t_arrive, j->t_prepare_start) + us_between(j->t_prepared, t0)));
  }
  metrics_->batch(batch.size());
  std::vector<const data::RegistrationInput*> inputs;
  for (auto& j : batch) inputs.push_back(&j->input);
  std::vector<engines::RegistrationResult> results;
  try {
    results = batch.front()->engine->register_batch(inputs);
  } catch (const std::exception& e) {
    results.assign(batch.size(), {});
    for (auto& r : results)
      r.status = Error{ErrorCode::kInternal, std::string("the engine failed: ") + e.what()};
  }
  if (results.size() != batch.size()) {
    results.assign(batch.size(), {});
    for (auto& r : results)
      r.status = Error{ErrorCode::kInternal, "the engine returned the wrong number of results"};
  }
  const auto t1 = Clock::now();
  wait_.observe(seconds(us_between(t0, t1)), batch.size());
  for (size_t i = 0; i < batch.size(); ++i) {
    metrics_->stage_time(Stage::kCompute, seconds(us_between(t0, t1)));
    if (!results[i].status) {
      finish(batch[i], results[i].status);
      continue;
    }
    answer(*batch[i], results[i], batch.size(), t1);
    finish(batch[i], {});
  }
}

// The response of a computed request (t1: the batch's compute ended).
void Server::Impl::answer(Job& j, const engines::RegistrationResult& r, std::size_t batch_size,
                          Clock::time_point t1) {
  std::optional<double> pixel_noise;
  for (const auto& [name, value] : r.diagnostics)
    if (name == engines::kDiagnosticPriorPixelNoise) pixel_noise = value;
  metrics_->result(j.engine_name, r.confident, r.agreement, pixel_noise,
                   engines::uncertain_reason_name(engines::uncertain_reason(r)));
  const auto t2 = Clock::now();
  ResponseContext c;
  c.request_id = j.id;
  c.engine = j.engine_name;
  c.batch_size = batch_size;
  c.depth_from_cache = j.depth_from_cache;
  c.queue_us = us_between(j.t_arrive, j.t_prepare_start) + us_between(j.t_prepared, j.t_batch_start);
  c.decode_us = us_between(j.t_prepare_start, j.t_decoded);
  c.prepare_us = us_between(j.t_decoded, j.t_prepared);
  c.compute_us = us_between(j.t_batch_start, t1);
  c.postprocess_us = us_between(t1, t2);
  c.total_us = us_between(j.t_arrive, t2);
  fill_response(r, c, j.response);
  metrics_->stage_time(Stage::kPostprocess, seconds(c.postprocess_us));
}

// ----------------------------------------------------------------------------------------------- other calls

// Uploads share the caller's bound, the drain and the queue's bound with Register; decoding and resizing take
// milliseconds, so they run on the preparation workers (counted in the queue until started).
void Server::Impl::put_depth_prior(const v1::PutDepthPriorRequest* request,
                                   v1::PutDepthPriorResponse* response, std::string caller,
                                   std::function<void(const Status&)> done) {
  const auto t0 = Clock::now();
  auto refuse = [&](const Status& st) {
    count("PutDepthPrior", st, 0, caller);
    done(st);
  };
  if (auto st = callers_.acquire(caller); !st) return refuse(st);
  if (draining_.load()) {
    callers_.release(caller);
    return refuse(Error{ErrorCode::kUnavailable, "the server is shutting down"});
  }
  if (auto st = queue_.enter(); !st) {
    callers_.release(caller);
    return refuse(st);
  }
  prepare_pool_->post([this, request, response, t0, caller = std::move(caller), done = std::move(done)] {
    queue_.leave();
    Status st;
    try {
      st = priors_->put(*request, response);
    } catch (const std::exception& e) {
      st = Error{ErrorCode::kInternal, e.what()};
    }
    count("PutDepthPrior", st, seconds(us_between(t0, Clock::now())), caller);
    callers_.release(caller);
    done(st);
  });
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
  info->set_protocol(options_.protocol_name);
}

// ----------------------------------------------------------------------------------------------- life cycle

Status Server::Impl::warm_up() {
  // One input of the protocol's size: a textured image, a plane 10 m ahead as prior, a cloud on that plane.
  const auto& s = options_.protocol;
  data::RegistrationInput in;
  in.id = "warm-up";
  in.image.width = s.crop_width;
  in.image.height = s.crop_height;
  in.image.rgb.resize(static_cast<size_t>(s.crop_width) * s.crop_height * 3);
  for (size_t i = 0; i < in.image.rgb.size(); ++i)
    in.image.rgb[i] = static_cast<std::uint8_t>((i * 37) % 251);
  in.camera = {360.0, 360.0, s.crop_width / 2.0, s.crop_height / 2.0, s.crop_width, s.crop_height};
  data::DepthPrior prior;
  prior.depth_m = data::GridF(s.crop_width, s.crop_height, 10.0f);
  prior.confidence = data::GridF(s.crop_width, s.crop_height, 1.0f);
  in.prior = std::move(prior);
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
      spdlog::info("warm-up: engine {} batch {} in {:.1f} ms", name, n,
                   static_cast<double>(us_between(t0, Clock::now())) / 1e3);
    }
  }
  return {};
}

Status Server::Impl::start() {
  if (auto st = options_.validate(); !st) return st;
  if (!engines_.count(options_.default_engine))
    return not_found("engine '" + options_.default_engine + "': not loaded");
  std::unique_ptr<RemoteStore> remote;
  if (!options_.depth_cache_remote.empty()) {
    auto r = make_redis_store(options_.depth_cache_remote, options_.remote_timeout, options_.remote_backoff,
                              options_.remote_ttl);
    if (!r) return r.error();
    remote = std::move(*r);
  }
  priors_ = std::make_unique<PriorResolver>(prior_sources(options_, limits_), std::move(remote));
  if (!options_.auth_tokens.empty()) {
    auth_ = std::make_unique<Authenticator>(options_.auth_tokens);
    if (auto st = auth_->reload(); !st) return st;
  }
  prepare_pool_ = std::make_unique<WorkerPool>(options_.prepare_workers);
  for (int i = 0; i < options_.lanes; ++i) lanes_.emplace_back([this] { lane_loop(); });
  auto frontend = GrpcFrontend::start(options_, *this);
  if (!frontend) {
    stop_workers();
    return frontend.error();
  }
  frontend_ = std::move(*frontend);
  if (options_.warm_up)
    if (auto st = warm_up(); !st) return st;
  frontend_->set_serving(true);
  return {};
}

// Runs what the workers and lanes have queued, then joins them.
void Server::Impl::stop_workers() {
  if (prepare_pool_) prepare_pool_->stop();
  batcher_.stop();
  for (auto& t : lanes_) t.join();
  lanes_.clear();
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
  if (frontend_) frontend_->shutdown(std::chrono::system_clock::now() + drain_timeout);
  stop_workers();
  if (frontend_) frontend_->wait();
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
  auto impl =
      std::make_unique<Impl>(options, std::move(engines), metrics ? metrics : std::make_shared<Metrics>());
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
