// Private to the server: the gRPC front end. It owns the listening ports (the main one, plaintext or TLS, and
// the optional plaintext probe port), the credentials and the reactors of i2p.v1.Registration; every call
// becomes a Pipeline call. Health (grpc.health.v1) is gRPC's default service, set through set_serving.
#pragma once

#include <chrono>
#include <memory>

#include "i2p/common/result.hpp"
#include "i2p/service/server.hpp"
#include "pipeline.hpp"

namespace grpc {
class Server;
class Service;
}  // namespace grpc

namespace i2p::service {

class GrpcFrontend {
 public:
  // Reads the certificates, binds the ports and starts serving with health NOT_SERVING. `pipeline` must
  // outlive the front end.
  static Result<std::unique_ptr<GrpcFrontend>> start(const ServerOptions& options, Pipeline& pipeline);
  ~GrpcFrontend();

  int port() const { return port_; }
  int health_port() const { return health_port_; }
  // grpc.health.v1 on both ports ("" and i2p.v1.Registration).
  void set_serving(bool serving);
  // NOT_SERVING and no new calls; pending calls run until `deadline` and are cancelled then (the pipeline
  // must still be running to answer them).
  void shutdown(std::chrono::system_clock::time_point deadline);
  // After shutdown(): returns once every call is answered, then closes the probe port.
  void wait();

 private:
  GrpcFrontend() = default;
  std::unique_ptr<grpc::Service> service_;
  std::unique_ptr<grpc::Server> server_, health_server_;
  int port_ = 0, health_port_ = 0;
};

}  // namespace i2p::service
