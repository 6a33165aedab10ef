// Private to the server: the interface between the gRPC front end (grpc_frontend.cpp: reactors, credentials,
// the listening ports) and the pipeline (server.cpp: admission, preparation, batching, lanes, answers). No
// gRPC types here: the front end turns a call into a Job (deadline and cancellation as plain values) and an
// Error into a grpc::Status.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "i2p/common/result.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/service/auth.hpp"
#include "i2p/service/batcher.hpp"
#include "i2p/v1/registration.pb.h"

namespace i2p::service {

namespace v1 = ::i2p::v1;
using Clock = std::chrono::steady_clock;

// One Register / RegisterStream request's trip through the pipeline.
struct Job {
  const char* method = "Register";
  const v1::RegisterRequest* request = nullptr;  // owned by the call; valid until done() runs
  v1::RegisterResponse* response = nullptr;      // owned by the call; filled before done(OK)
  std::function<void(const Status&)> done;       // answers the call; runs exactly once
  SteadyTime deadline = SteadyTime::max();       // the call's deadline on the steady clock (max = none)
  std::function<bool()> cancelled;               // the client cancelled the call (may be empty)
  std::string caller = kAnonymousCaller;         // the token's name (TokenTable), never the token

  // Filled by the pipeline.
  Clock::time_point t_arrive, t_prepare_start, t_decoded, t_prepared, t_batch_start;
  std::string id;
  std::shared_ptr<const engines::Engine> engine;
  std::string engine_name;
  data::RegistrationInput input;
  bool depth_from_cache = false;
  bool admitted = false;        // counted in the queue depth
  bool answered = false;        // done() has run
  bool caller_counted = false;  // counted in the caller's in-flight bound
  std::string prior_key;        // content key of an inline prior, once computed
};
using JobPtr = std::shared_ptr<Job>;

// What the front end asks of the pipeline. Every method may be called from any gRPC thread and never blocks
// on computation.
class Pipeline {
 public:
  virtual ~Pipeline() = default;
  // The caller's name for the call's `authorization` metadata value (nullptr: none was sent), or
  // kUnauthenticated with a short reason.
  virtual Result<std::string> authenticate(const std::string_view* authorization) const = 0;
  // Register and RegisterStream: answers through job->done exactly once.
  virtual void submit(JobPtr job) = 0;
  // PutDepthPrior of `caller`: answers through `done` exactly once, possibly on another thread; request and
  // response stay valid until then.
  virtual void put_depth_prior(const v1::PutDepthPriorRequest* request, v1::PutDepthPriorResponse* response,
                               std::string caller, std::function<void(const Status&)> done) = 0;
  virtual void fill_info(v1::ServerInfo* info) const = 0;
  // Counts a call the front end answered itself (refused credentials, GetServerInfo).
  virtual void count(const char* method, const Status& status, double seconds, const std::string& caller) = 0;
  // Requests of one stream unanswered or unwritten before its reads pause.
  virtual std::size_t stream_window() const = 0;
};

}  // namespace i2p::service
