#include "i2p/service/server.hpp"

namespace i2p::service {

Status ServerOptions::validate() const {
  if (max_batch < 1) return invalid_argument("max_batch must be >= 1");
  if (max_queue_delay_us < 0) return invalid_argument("max_queue_delay_us must be >= 0");
  if (max_queue < 1) return invalid_argument("max_queue must be >= 1");
  if (lanes < 1 || lanes > 256) return invalid_argument("lanes must be in 1..256");
  if (prepare_workers < 1 || prepare_workers > 256)
    return invalid_argument("prepare_workers must be in 1..256");
  if (max_message_bytes < (1u << 20) || max_message_bytes > (2047ull << 20))
    return invalid_argument("max_message_bytes must be in 1 MiB..2047 MiB");
  if (device != "cpu") {
    if (device.rfind("cuda", 0) == 0)
      return Error{ErrorCode::kUnimplemented,
                   "device '" + device +
                       "': this build has no CUDA lanes (Debian's LibTorch is CPU-only); "
                       "use --device cpu"};
    return invalid_argument("device '" + device + "': expected cpu or cuda:N");
  }
  if (tls_cert.empty() != tls_key.empty()) return invalid_argument("--tls-cert and --tls-key go together");
  if (!tls_client_ca.empty() && tls_cert.empty())
    return invalid_argument("--tls-client-ca needs --tls-cert and --tls-key (client certificates need TLS)");
  if (max_inflight_per_caller < 0) return invalid_argument("max_inflight_per_caller must be >= 0");
  if (!(drain_grace_s >= 0)) return invalid_argument("drain_grace_s must be >= 0");
  if (!depth_dir.empty() && !std::filesystem::is_directory(depth_dir))
    return not_found("depth_dir '" + depth_dir.string() + "' is not a directory");
  return protocol.validate();
}

}  // namespace i2p::service
