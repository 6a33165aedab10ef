// i2p-null-server: the serving-overhead baseline of `make bench`. Same API (i2p.v1.Registration) and the same
// message limits as i2p-server, but Register answers at once with the identity pose: no decoding, no queue,
// no engine. i2p-server --engine identity against this, under the same i2p-client bench load, measures what
// the service's own machinery (validation, decoding, preparation, batching, metrics) costs.
#include <grpcpp/grpcpp.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdio>

#include "i2p/api/allocator.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/v1/registration.grpc.pb.h"

namespace {

class NullService final : public i2p::v1::Registration::CallbackService {
 public:
  grpc::ServerUnaryReactor* Register(grpc::CallbackServerContext* ctx, const i2p::v1::RegisterRequest* req,
                                     i2p::v1::RegisterResponse* resp) override {
    resp->set_request_id(req->request_id());
    i2p::api::to_proto(i2p::geometry::Pose{}, resp->mutable_t_cam_cloud());
    resp->set_engine("null");
    resp->set_batch_size(1);
    auto* reactor = ctx->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  grpc::ServerUnaryReactor* PutDepthPrior(grpc::CallbackServerContext* ctx,
                                          const i2p::v1::PutDepthPriorRequest* req,
                                          i2p::v1::PutDepthPriorResponse* resp) override {
    resp->set_key(req->key());
    auto* reactor = ctx->DefaultReactor();
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
};

// The same on gRPC's synchronous API (its own thread pool): whichever of the two is faster is the baseline.
class NullSyncService final : public i2p::v1::Registration::Service {
 public:
  grpc::Status Register(grpc::ServerContext*, const i2p::v1::RegisterRequest* req,
                        i2p::v1::RegisterResponse* resp) override {
    resp->set_request_id(req->request_id());
    i2p::api::to_proto(i2p::geometry::Pose{}, resp->mutable_t_cam_cloud());
    resp->set_engine("null");
    resp->set_batch_size(1);
    return grpc::Status::OK;
  }
};

}  // namespace

int main(int argc, char** argv) {
  std::string listen = "127.0.0.1:0";
  double max_message_mb = 64;
  CLI::App app{"i2p-null-server: answers Register at once (the serving-overhead baseline)"};
  app.add_option("--listen", listen, "host:port (port 0 picks one)")->capture_default_str();
  app.add_option("--max-message-mb", max_message_mb, "Message size limit (MiB)")->capture_default_str();
  std::string api = "callback";

  app.add_option("--api", api, "gRPC server API: callback or sync")
      ->check(CLI::IsMember({"callback", "sync"}))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  i2p::api::tune_allocator_for_large_messages();  // as i2p-server does: the baseline gets the same help
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  NullService service;
  NullSyncService sync_service;

  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(listen, grpc::InsecureServerCredentials(), &port);
  builder.SetMaxReceiveMessageSize(static_cast<int>(max_message_mb * 1024 * 1024));
  builder.SetMaxSendMessageSize(static_cast<int>(max_message_mb * 1024 * 1024));
  if (api == "sync")
    builder.RegisterService(&sync_service);
  else
    builder.RegisterService(&service);
  auto server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::fprintf(stderr, "i2p-null-server: could not listen on %s\n", listen.c_str());
    return 1;
  }
  std::printf("i2p-null-server listening on port %d\n", port);
  std::fflush(stdout);
  int sig = 0;
  sigwait(&signals, &sig);
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  return 0;
}
