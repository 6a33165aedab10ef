#include "grpc_frontend.hpp"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <deque>
#include <mutex>

#include "i2p/api/convert.hpp"
#include "i2p/common/file.hpp"
#include "i2p/common/text.hpp"
#include "i2p/service/response.hpp"
#include "i2p/v1/registration.grpc.pb.h"

namespace i2p::service {
namespace {

grpc::Status to_grpc(const Status& st) {
  if (st) return grpc::Status::OK;
  return {static_cast<grpc::StatusCode>(api::grpc_code(st.error().code)), st.error().message};
}

// The call's deadline on the steady clock (max = none).
SteadyTime steady_deadline(const grpc::CallbackServerContext& ctx) {
  const auto deadline = ctx.deadline();
  const auto now = std::chrono::system_clock::now();
  if (deadline == std::chrono::system_clock::time_point::max() ||
      deadline - now > std::chrono::hours(24 * 365))
    return SteadyTime::max();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(deadline - now);
}

// A Job for one request of a call (its deadline and cancellation, the caller).
JobPtr make_job(const char* method, grpc::CallbackServerContext* ctx, std::string caller) {
  auto job = std::make_shared<Job>();
  job->method = method;
  job->deadline = steady_deadline(*ctx);
  job->cancelled = [ctx] { return ctx->IsCancelled(); };
  job->caller = std::move(caller);
  return job;
}

// A PEM file's text (`flag` names it in errors).
Result<std::string> read_pem(const std::filesystem::path& path, const std::string& flag) {
  auto text = read_file(path, flag);
  if (!text) return text.error();
  if (text->find("-----BEGIN ") == std::string::npos)
    return invalid_argument(flag + " " + path.string() + ": not a PEM file (no -----BEGIN line)");
  return text;
}

Result<std::shared_ptr<grpc::ServerCredentials>> credentials(const ServerOptions& o) {
  if (o.tls_cert.empty()) return grpc::InsecureServerCredentials();
  auto cert = read_pem(o.tls_cert, "--tls-cert");
  if (!cert) return cert.error();
  auto key = read_pem(o.tls_key, "--tls-key");
  if (!key) return key.error();
  grpc::SslServerCredentialsOptions tls(o.tls_client_ca.empty()
                                            ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                            : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  if (!o.tls_client_ca.empty()) {
    auto ca = read_pem(o.tls_client_ca, "--tls-client-ca");
    if (!ca) return ca.error();
    tls.pem_root_certs = *ca;
  }
  tls.pem_key_cert_pairs.push_back({*key, *cert});
  return grpc::SslServerCredentials(tls);
}

// Bidirectional stream: each request read is submitted at once (several may be in flight); responses are
// written one at a time in completion order. At most `window` requests of one stream are unanswered or
// unwritten; beyond that the next read waits (backpressure on a client that sends faster than it reads). The
// stream finishes when the client has half-closed and every request has been answered (or when the client
// goes away).
class StreamReactor final : public grpc::ServerBidiReactor<v1::RegisterRequest, v1::RegisterResponse> {
 public:
  StreamReactor(grpc::CallbackServerContext* ctx, Pipeline& pipeline, std::string caller)
      : ctx_(ctx), pipeline_(pipeline), window_(pipeline.stream_window()), caller_(std::move(caller)) {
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
    auto job = make_job("RegisterStream", ctx_, caller_);
    job->request = request.get();
    job->response = response.get();
    job->done = [this, job_id = std::weak_ptr<Job>(job), request, response](const Status& st) {
      if (!st) {
        const auto j = job_id.lock();
        // The id as the pipeline bounded it (or cut like it, should the job be gone).
        fill_error_response(j ? j->id : request->request_id().substr(0, 128), api::grpc_code(st.error().code),
                            st.error().message, response.get());
      }
      write(response);
    };
    pipeline_.submit(std::move(job));
    {
      std::lock_guard lock(mutex_);
      if (outstanding_ + writes_.size() >= window_) {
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
    if (!read_paused_ || reads_done_ || outstanding_ + writes_.size() >= window_) return false;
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
  Pipeline& pipeline_;
  const size_t window_;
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
  explicit RegistrationService(Pipeline& pipeline) : pipeline_(pipeline) {}

  grpc::ServerUnaryReactor* Register(grpc::CallbackServerContext* ctx, const v1::RegisterRequest* request,
                                     v1::RegisterResponse* response) override {
    return unary(ctx, "Register", [&](grpc::ServerUnaryReactor* reactor, std::string caller) {
      auto job = make_job("Register", ctx, std::move(caller));
      job->request = request;
      job->response = response;
      job->done = [reactor](const Status& st) { reactor->Finish(to_grpc(st)); };
      pipeline_.submit(std::move(job));
    });
  }

  grpc::ServerBidiReactor<v1::RegisterRequest, v1::RegisterResponse>* RegisterStream(
      grpc::CallbackServerContext* ctx) override {
    auto caller = authenticated(*ctx, "RegisterStream");
    if (!caller) return new RefusedStream(to_grpc(caller.error()));
    return new StreamReactor(ctx, pipeline_, std::move(*caller));
  }

  grpc::ServerUnaryReactor* PutDepthPrior(grpc::CallbackServerContext* ctx,
                                          const v1::PutDepthPriorRequest* request,
                                          v1::PutDepthPriorResponse* response) override {
    return unary(ctx, "PutDepthPrior", [&](grpc::ServerUnaryReactor* reactor, std::string caller) {
      pipeline_.put_depth_prior(request, response, std::move(caller),
                                [reactor](const Status& st) { reactor->Finish(to_grpc(st)); });
    });
  }

  grpc::ServerUnaryReactor* GetServerInfo(grpc::CallbackServerContext* ctx, const v1::GetServerInfoRequest*,
                                          v1::ServerInfo* info) override {
    const auto t0 = Clock::now();
    return unary(ctx, "GetServerInfo", [&](grpc::ServerUnaryReactor* reactor, const std::string& caller) {
      pipeline_.fill_info(info);
      pipeline_.count("GetServerInfo", {}, std::chrono::duration<double>(Clock::now() - t0).count(), caller);
      reactor->Finish(grpc::Status::OK);
    });
  }

 private:
  // A unary call: authenticated first (refused at once), then run(reactor, caller), which finishes the
  // reactor exactly once, now or later.
  template <class Run>
  grpc::ServerUnaryReactor* unary(grpc::CallbackServerContext* ctx, const char* method, Run run) {
    auto* reactor = ctx->DefaultReactor();
    auto caller = authenticated(*ctx, method);
    if (!caller)
      reactor->Finish(to_grpc(caller.error()));
    else
      run(reactor, std::move(*caller));
    return reactor;
  }

  // The caller's name, or the refusal (counted under caller "unauthenticated" and logged without the token).
  Result<std::string> authenticated(const grpc::CallbackServerContext& ctx, const char* method) {
    const auto& md = ctx.client_metadata();
    const auto it = md.find("authorization");
    std::string_view value;
    if (it != md.end()) value = std::string_view(it->second.data(), it->second.size());
    auto caller = pipeline_.authenticate(it != md.end() ? &value : nullptr);
    if (!caller) {
      pipeline_.count(method, caller.error(), 0, kUnauthenticatedCaller);
      spdlog::debug("{} from {}: UNAUTHENTICATED ({})", method, excerpt(ctx.peer(), 80),
                    caller.error().message);
    }
    return caller;
  }

  Pipeline& pipeline_;
};

}  // namespace

Result<std::unique_ptr<GrpcFrontend>> GrpcFrontend::start(const ServerOptions& options, Pipeline& pipeline) {
  auto creds = credentials(options);
  if (!creds) return creds.error();
  std::unique_ptr<GrpcFrontend> f(new GrpcFrontend);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  f->service_ = std::make_unique<RegistrationService>(pipeline);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen, *creds, &f->port_);
  builder.SetMaxReceiveMessageSize(static_cast<int>(options.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(options.max_message_bytes));
  builder.RegisterService(f->service_.get());
  f->server_ = builder.BuildAndStart();
  if (!f->server_ || f->port_ == 0)
    return Error{ErrorCode::kIoError,
                 "could not listen on " + options.listen +
                     (options.tls_cert.empty() ? "" : " (or the TLS certificate and key do not match)")};
  f->set_serving(false);
  if (!options.health_listen.empty()) {
    // A server of gRPC's default health service alone (and reflection, which every server here has).
    grpc::ServerBuilder hb;
    hb.AddListeningPort(options.health_listen, grpc::InsecureServerCredentials(), &f->health_port_);
    f->health_server_ = hb.BuildAndStart();
    if (!f->health_server_ || f->health_port_ == 0) {
      f->shutdown(std::chrono::system_clock::now());
      f->wait();
      return Error{ErrorCode::kIoError, "could not listen on --health-listen " + options.health_listen};
    }
    f->set_serving(false);
  }
  return f;
}

GrpcFrontend::~GrpcFrontend() = default;

void GrpcFrontend::set_serving(bool serving) {
  if (server_) server_->GetHealthCheckService()->SetServingStatus(serving);
  if (health_server_) {
    health_server_->GetHealthCheckService()->SetServingStatus(serving);
    health_server_->GetHealthCheckService()->SetServingStatus("i2p.v1.Registration", serving);
  }
}

void GrpcFrontend::shutdown(std::chrono::system_clock::time_point deadline) {
  set_serving(false);
  // Stops accepting calls, waits for the pending ones until the deadline, then cancels the rest (queued
  // requests see the cancellation at the batcher and are answered CANCELLED). Returns when all are answered.
  if (server_) server_->Shutdown(deadline);
}

void GrpcFrontend::wait() {
  if (server_) server_->Wait();
  if (health_server_) {
    health_server_->Shutdown(std::chrono::system_clock::now());
    health_server_->Wait();
  }
}

}  // namespace i2p::service
