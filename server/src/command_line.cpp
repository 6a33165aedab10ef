#include "i2p/service/command_line.hpp"

#include <CLI/CLI.hpp>
#include <sstream>

namespace i2p::service {

ParsedCommandLine parse_server_command_line(int argc, const char* const* argv) {
  ParsedCommandLine result;
  ServerCommandLine c;
  ServerOptions& o = c.options;
  std::string& metrics_listen = c.metrics_listen;
  std::string& log_level = c.log_level;
  std::vector<std::string>& engine_list = c.engines;
  double depth_cache_mb = static_cast<double>(o.depth_cache_bytes >> 20);
  double max_message_mb = static_cast<double>(o.max_message_bytes >> 20);
  std::string depth_dir;
  std::string& depth_dir_kind = c.depth_dir_kind;
  double& drain_timeout_s = c.drain_timeout_s;

  CLI::App app{"i2p-server: image-to-point-cloud registration over gRPC (i2p.v1.Registration)"};
  app.set_config("--config", "", "Read options from this file (key = value, the long flag names)");
  app.add_option("--listen", o.listen, "gRPC address (host:port; port 0 picks a free one)")
      ->capture_default_str();
  app.add_option("--metrics-listen", metrics_listen, "Prometheus /metrics address (empty = off)")
      ->capture_default_str();
  app.add_option("--engine", o.default_engine, "Default engine")->capture_default_str();
  app.add_option(
         "--engines", engine_list,
         "Engines requests may name, comma-separated (default: the default engine and identity; oracle "
         "needs ground truth and cannot be served)")
      ->delimiter(',');
  app.add_option("--checkpoint", o.checkpoint, "Weights for engines that have them");
  std::vector<std::string>& geometric_settings = c.geometric_settings;
  app.add_option("--geometric-setting", geometric_settings,
                 "Setting of the geometric engine, key=value (repeatable; the fields of GeometricSettings)");
  app.add_option("--protocol", o.protocol_name,
                 "Input geometry: kitti (scale 0.5, 512x160) or nuscenes (scale 0.2, 320x160); 40,960 "
                 "points, 0.1 m voxels")
      ->check(CLI::IsMember({"kitti", "nuscenes"}))
      ->capture_default_str();
  app.add_option("--max-batch", o.max_batch, "Most requests per engine call")->capture_default_str();
  app.add_option("--max-queue-delay-us", o.max_queue_delay_us,
                 "Longest a request waits for its batch to fill")
      ->capture_default_str();
  app.add_option("--max-queue", o.max_queue, "Requests admitted and not yet batched; beyond -> UNAVAILABLE")
      ->capture_default_str();
  app.add_option("--lanes", o.lanes, "Execution lanes (CPU workers), one batch each at a time")
      ->capture_default_str();
  app.add_option("--prepare-workers", o.prepare_workers, "Threads decoding and preparing requests")
      ->capture_default_str();
  app.add_option("--device", o.device, "cpu (CUDA lanes need a CUDA LibTorch build)")->capture_default_str();
  app.add_option("--depth-cache-mb", depth_cache_mb, "Byte budget of the depth-prior cache (MiB)")
      ->capture_default_str();
  app.add_option(
      "--depth-cache", o.depth_cache_remote,
      "Shared second tier behind the in-process cache: redis://HOST:PORT[/DB] (empty = in-process only)");
  double remote_ttl_s = static_cast<double>(o.remote_ttl.count());
  app.add_option("--depth-cache-ttl-s", remote_ttl_s, "Expiry of entries in the shared tier (0 = never)")
      ->capture_default_str();
  app.add_option("--depth-dir", depth_dir, "Folder of <key>.npy + <key>.confidence.npy read on a cache miss");
  app.add_option("--depth-dir-confidence-kind", depth_dir_kind, "What the folder's confidence maps hold")
      ->check(CLI::IsMember({"uncertainty", "confidence"}))
      ->capture_default_str();
  app.add_option("--max-message-mb", max_message_mb, "gRPC message size limit, both ways (MiB)")
      ->capture_default_str();
  app.add_option("--drain-timeout-s", drain_timeout_s, "On SIGTERM: how long queued work may still finish")
      ->capture_default_str();
  app.add_option(
         "--drain-grace-s", o.drain_grace_s,
         "On SIGTERM: NOT_SERVING but still accepting calls this long, so load balancers move away first")
      ->capture_default_str();
  std::string tls_cert, tls_key, tls_client_ca, auth_tokens;
  app.add_option("--tls-cert", tls_cert, "PEM certificate chain: serve TLS only (with --tls-key)");
  app.add_option("--tls-key", tls_key, "PEM private key of --tls-cert");
  app.add_option("--tls-client-ca", tls_client_ca, "PEM CA: require client certificates it signed (mTLS)");
  app.add_option(
      "--auth-tokens", auth_tokens,
      "File of `NAME TOKEN` lines: i2p.v1 calls need `authorization: Bearer TOKEN` (SIGHUP re-reads it)");
  app.add_option(
      "--health-listen", o.health_listen,
      "Plaintext port serving grpc.health.v1 Check alone, for probes that cannot speak TLS (empty = off)");
  app.add_option("--max-inflight-per-caller", o.max_inflight_per_caller,
                 "Requests one caller may have in flight; beyond -> RESOURCE_EXHAUSTED (0 = no bound)")
      ->capture_default_str();
  app.add_option("--log-level", log_level, "trace, debug (every request), info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}))
      ->capture_default_str();
  bool no_deadline_admission = false;
  app.add_flag("--no-deadline-admission", no_deadline_admission,
               "Queue every admitted request, even when its deadline is shorter than the predicted wait");
  bool no_warm_up = false;
  app.add_flag("--no-warm-up", no_warm_up, "Report SERVING without running the engines first");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    std::ostringstream out, err;
    result.exit_code = app.exit(e, out, err);
    result.output = out.str() + err.str();
    return result;
  }
  if (!(depth_cache_mb >= 0) || !(max_message_mb >= 1 && max_message_mb <= 2047) || !(drain_timeout_s >= 0) ||
      !(remote_ttl_s >= 0 && remote_ttl_s < 1e9) || !(depth_cache_mb < 1e7)) {
    result.exit_code = 2;
    result.output =
        "configuration: --depth-cache-mb must be in 0..1e7, --max-message-mb in 1..2047, "
        "--drain-timeout-s >= 0, --depth-cache-ttl-s in 0..1e9\n";
    return result;
  }
  o.protocol = *data::protocol_by_name(o.protocol_name);  // checked by IsMember above
  o.depth_cache_bytes = static_cast<size_t>(depth_cache_mb * 1024 * 1024);
  o.remote_ttl = std::chrono::seconds(static_cast<long>(remote_ttl_s));
  o.max_message_bytes = static_cast<size_t>(max_message_mb * 1024 * 1024);
  o.depth_dir = depth_dir;
  o.depth_dir_kind = *data::parse_confidence_kind(depth_dir_kind);
  o.warm_up = !no_warm_up;
  o.admit_by_deadline = !no_deadline_admission;
  o.tls_cert = tls_cert;
  o.tls_key = tls_key;
  o.tls_client_ca = tls_client_ca;
  o.auth_tokens = auth_tokens;
  if (auto st = o.validate(); !st) {
    result.exit_code = 2;
    result.output = "configuration: " + st.error().message + "\n";
    return result;
  }
  result.config = std::move(c);
  return result;
}

}  // namespace i2p::service
