// The answer to one Register / RegisterStream request, built from the engine's result: proto messages only,
// no gRPC types.
#pragma once

#include <cstdint>
#include <string>

#include "i2p/common/result.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/v1/registration.pb.h"

namespace i2p::service {

namespace v1 = ::i2p::v1;

// What the service adds to an engine's result.
struct ResponseContext {
  std::string request_id;
  std::string engine;
  std::size_t batch_size = 1;
  bool depth_from_cache = false;
  // Microseconds of each step (RegisterResponse.timings).
  std::int64_t queue_us = 0, decode_us = 0, prepare_us = 0, compute_us = 0, postprocess_us = 0, total_us = 0;
};

// Fills `out` (cleared first) from a successful result. Precondition: result.status is ok.
void fill_response(const engines::RegistrationResult& result, const ResponseContext& context,
                   v1::RegisterResponse* out);

// A RegisterStream frame that failed: request_id and error (`grpc_code` is the grpc::StatusCode number) only.
void fill_error_response(const std::string& request_id, int grpc_code, const std::string& message,
                         v1::RegisterResponse* out);

}  // namespace i2p::service
