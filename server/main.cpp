// i2p-server: the registration service. Flags, or the same keys in a config file (--config, INI/TOML as
// CLI11 reads them: `max-batch = 8`). SIGTERM / SIGINT drain: health NOT_SERVING at once while calls are
// still accepted for --drain-grace-s (a second signal ends the grace), then no new calls, queued and running
// requests finished (cancelled after --drain-timeout-s), exit 0. SIGHUP re-reads --auth-tokens.
#include <CLI/CLI.hpp>
#include <prometheus/exposer.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <csignal>
#include <iostream>

#include "i2p/api/allocator.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/service/server.hpp"

int main(int argc, char** argv) {
  using namespace i2p;
  service::ServerOptions o;
  std::string metrics_listen = "0.0.0.0:8002";  // Triton's metrics port; Prometheus itself uses 9090
  std::string log_level = "info";
  std::vector<std::string> engine_list;
  double depth_cache_mb = static_cast<double>(o.depth_cache_bytes >> 20);
  double max_message_mb = static_cast<double>(o.max_message_bytes >> 20);
  std::string depth_dir, depth_dir_kind = "uncertainty";
  double drain_timeout_s = 30;

  CLI::App app{"i2p-server: image-to-point-cloud registration over gRPC (i2p.v1.Registration)"};
  app.set_config("--config", "", "Read options from this file (key = value, the long flag names)");
  app.add_option("--listen", o.listen, "gRPC address (host:port; port 0 picks a free one)")->capture_default_str();
  app.add_option("--metrics-listen", metrics_listen, "Prometheus /metrics address (empty = off)")->capture_default_str();
  app.add_option("--engine", o.default_engine, "Default engine")
      ->capture_default_str();
  app.add_option("--engines", engine_list,
                 "Engines requests may name, comma-separated (default: the default engine and identity; oracle "
                 "needs ground truth and cannot be served)")
      ->delimiter(',');
  app.add_option("--checkpoint", o.checkpoint, "Weights for engines that have them");
  std::vector<std::string> geometric_settings;
  app.add_option("--geometric-setting", geometric_settings,
                 "Setting of the geometric engine, key=value (repeatable; the fields of GeometricSettings)");
  app.add_option("--max-batch", o.max_batch, "Most requests per engine call")->capture_default_str();
  app.add_option("--max-queue-delay-us", o.max_queue_delay_us, "Longest a request waits for its batch to fill")
      ->capture_default_str();
  app.add_option("--max-queue", o.max_queue, "Requests admitted and not yet batched; beyond -> UNAVAILABLE")
      ->capture_default_str();
  app.add_option("--lanes", o.lanes, "Execution lanes (CPU workers), one batch each at a time")->capture_default_str();
  app.add_option("--prepare-workers", o.prepare_workers, "Threads decoding and preparing requests")->capture_default_str();
  app.add_option("--device", o.device, "cpu (CUDA lanes need a CUDA LibTorch build)")->capture_default_str();
  app.add_option("--depth-cache-mb", depth_cache_mb, "Byte budget of the depth-prior cache (MiB)")->capture_default_str();
  app.add_option("--depth-cache", o.depth_cache_remote,
                 "Shared second tier behind the in-process cache: redis://HOST:PORT[/DB] (empty = in-process only)");
  double remote_ttl_s = static_cast<double>(o.remote_ttl.count());
  app.add_option("--depth-cache-ttl-s", remote_ttl_s, "Expiry of entries in the shared tier (0 = never)")
      ->capture_default_str();
  app.add_option("--depth-dir", depth_dir, "Folder of <key>.npy + <key>.confidence.npy read on a cache miss");
  app.add_option("--depth-dir-confidence-kind", depth_dir_kind, "What the folder's confidence maps hold")
      ->check(CLI::IsMember({"uncertainty", "confidence"}))
      ->capture_default_str();
  app.add_option("--max-message-mb", max_message_mb, "gRPC message size limit, both ways (MiB)")->capture_default_str();
  app.add_option("--drain-timeout-s", drain_timeout_s, "On SIGTERM: how long queued work may still finish")
      ->capture_default_str();
  app.add_option("--drain-grace-s", o.drain_grace_s,
                 "On SIGTERM: NOT_SERVING but still accepting calls this long, so load balancers move away first")
      ->capture_default_str();
  std::string tls_cert, tls_key, tls_client_ca, auth_tokens;
  app.add_option("--tls-cert", tls_cert, "PEM certificate chain: serve TLS only (with --tls-key)");
  app.add_option("--tls-key", tls_key, "PEM private key of --tls-cert");
  app.add_option("--tls-client-ca", tls_client_ca, "PEM CA: require client certificates it signed (mTLS)");
  app.add_option("--auth-tokens", auth_tokens,
                 "File of `NAME TOKEN` lines: i2p.v1 calls need `authorization: Bearer TOKEN` (SIGHUP re-reads it)");
  app.add_option("--health-listen", o.health_listen,
                 "Plaintext port serving grpc.health.v1 Check alone, for probes that cannot speak TLS (empty = off)");
  app.add_option("--max-inflight-per-caller", o.max_inflight_per_caller,
                 "Requests one caller may have in flight; beyond -> RESOURCE_EXHAUSTED (0 = no bound)")
      ->capture_default_str();
  app.add_option("--log-level", log_level, "trace, debug (every request), info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}))
      ->capture_default_str();
  bool no_warm_up = false;
  app.add_flag("--no-warm-up", no_warm_up, "Report SERVING without running the engines first");
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGPIPE, SIG_IGN);  // a peer (Redis, a client) going away must be an error, not the end
  i2p::api::tune_allocator_for_large_messages();

  spdlog::set_level(spdlog::level::from_str(log_level));
  if (!(depth_cache_mb >= 0) || !(max_message_mb >= 1 && max_message_mb <= 2047) || !(drain_timeout_s >= 0)) {
    spdlog::error("configuration: --depth-cache-mb must be >= 0, --max-message-mb in 1..2047, --drain-timeout-s >= 0");
    return 2;
  }
  o.depth_cache_bytes = static_cast<size_t>(depth_cache_mb * 1024 * 1024);
  o.remote_ttl = std::chrono::seconds(static_cast<long>(std::max(0.0, remote_ttl_s)));
  o.max_message_bytes = static_cast<size_t>(max_message_mb * 1024 * 1024);
  o.depth_dir = depth_dir;
  o.depth_dir_kind = *data::parse_confidence_kind(depth_dir_kind);
  o.warm_up = !no_warm_up;
  o.tls_cert = tls_cert;
  o.tls_key = tls_key;
  o.tls_client_ca = tls_client_ca;
  o.auth_tokens = auth_tokens;
  if (auto st = o.validate(); !st) {
    spdlog::error("configuration: {}", st.error().message);
    return 2;
  }

  // Block the shutdown signals in every thread; the main thread waits for them with sigwait.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  if (engine_list.empty()) {
    engine_list.push_back(o.default_engine);
    if (o.default_engine != "identity") engine_list.push_back("identity");
  } else if (std::find(engine_list.begin(), engine_list.end(), o.default_engine) == engine_list.end()) {
    engine_list.push_back(o.default_engine);
  }
  const bool serves_geometric = std::find(engine_list.begin(), engine_list.end(), "geometric") != engine_list.end();
  if (!geometric_settings.empty() && !serves_geometric) {
    std::string served;
    for (const auto& n : engine_list) served += (served.empty() ? "" : ",") + n;
    spdlog::error("configuration: --geometric-setting given, but the geometric engine is not served (engines: {})", served);
    return 2;
  }
  service::EngineMap engines;
  engines::EngineOptions eo;
  eo.checkpoint = o.checkpoint;
  for (const auto& name : engine_list) {
    if (name == "oracle") {
      spdlog::error("engine oracle: needs ground truth, which only an evaluation harness has");
      return 2;
    }
    eo.settings = name == "geometric" ? geometric_settings : std::vector<std::string>{};
    auto e = engines::make_engine(name, eo);
    if (!e) {
      spdlog::error("engine {}: {}", name, e.error().message);
      return 2;
    }
    engines[name] = std::shared_ptr<const engines::Engine>(std::move(*e));
  }
  if (!geometric_settings.empty()) {
    // make_engine accepted them, so they parse here too; the log shows every field, not only the overrides.
    std::string text = engines::geometric_settings_text(engines::parse_geometric_settings(geometric_settings).value());
    std::replace(text.begin(), text.end(), '\n', ';');
    spdlog::info("geometric engine settings (effective, {} overridden): {}", geometric_settings.size(), text);
  }

  std::string loaded;
  for (const auto& [name, e] : engines) loaded += (loaded.empty() ? "" : ",") + name;
  spdlog::info(
      "i2p-server {} configuration: listen={} metrics-listen={} engine={} engines={} checkpoint='{}' device={} "
      "max-batch={} max-queue-delay-us={} max-queue={} lanes={} prepare-workers={} depth-cache-mb={} depth-cache='{}' depth-dir='{}' "
      "depth-dir-confidence-kind={} max-message-mb={} drain-timeout-s={} drain-grace-s={} input={}x{} image-scale={} "
      "points={} voxel-m={} tls={} client-certificates={} auth-tokens='{}' max-inflight-per-caller={}",
      service::build_version(), o.listen, metrics_listen, o.default_engine, loaded, o.checkpoint, o.device, o.max_batch,
      o.max_queue_delay_us, o.max_queue, o.lanes, o.prepare_workers, depth_cache_mb, o.depth_cache_remote, depth_dir, depth_dir_kind,
      max_message_mb, drain_timeout_s, o.drain_grace_s, o.protocol.crop_width, o.protocol.crop_height,
      o.protocol.image_scale, o.protocol.num_points, o.protocol.voxel_m, !tls_cert.empty(), !tls_client_ca.empty(),
      auth_tokens, o.max_inflight_per_caller);

  auto metrics = std::make_shared<service::Metrics>();
  std::unique_ptr<prometheus::Exposer> exposer;
  if (!metrics_listen.empty()) {
    try {
      exposer = std::make_unique<prometheus::Exposer>(metrics_listen, 2);
    } catch (const std::exception& e) {
      spdlog::error("--metrics-listen {}: {}", metrics_listen, e.what());
      return 2;
    }
    exposer->RegisterCollectable(metrics->registry());
    exposer->RegisterCollectable(metrics->state_collectable());
    spdlog::info("metrics on {} (port {}), path /metrics", metrics_listen, exposer->GetListeningPorts().at(0));
  }

  auto server = service::Server::start(o, std::move(engines), metrics);
  if (!server) {
    spdlog::error("start-up failed: {}", server.error().message);
    return 1;
  }
  spdlog::info("serving i2p.v1.Registration on port {} (health SERVING), {}{}", (*server)->port(),
               tls_cert.empty() ? "plaintext" : tls_client_ca.empty() ? "TLS" : "TLS with client certificates",
               auth_tokens.empty() ? "" : ", bearer tokens");
  if ((*server)->health_port() != 0)
    spdlog::info("health probes (plaintext, grpc.health.v1 Check only) on port {}", (*server)->health_port());
  if (tls_cert.empty() && o.listen.rfind("127.", 0) != 0 && o.listen.rfind("localhost", 0) != 0)
    spdlog::warn("listening on {} in plaintext: anyone who reaches the port can use it (see --tls-cert, --auth-tokens)",
                 o.listen);

  int sig = 0;
  for (;;) {
    sigwait(&signals, &sig);
    if (sig != SIGHUP) break;
    if (auto st = (*server)->reload_tokens(); st)
      spdlog::info("SIGHUP: tokens re-read from {}", auth_tokens);
    else
      spdlog::error("SIGHUP: {} (the previous tokens stay in force)", st.error().message);
  }
  const char* name = sig == SIGTERM ? "SIGTERM" : "SIGINT";
  (*server)->begin_drain();
  if (o.drain_grace_s > 0) {
    spdlog::info("{} received: health NOT_SERVING, still accepting calls for {} s (a second signal skips it)", name,
                 o.drain_grace_s);
    const auto grace = std::chrono::duration<double>(o.drain_grace_s);
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::nanoseconds>(grace);
    for (;;) {
      const auto left = until - std::chrono::steady_clock::now();
      if (left <= std::chrono::nanoseconds(0)) break;
      const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(left).count();
      const timespec ts{static_cast<time_t>(ns / 1000000000), static_cast<long>(ns % 1000000000)};
      const int got = sigtimedwait(&signals, nullptr, &ts);
      if (got == SIGTERM || got == SIGINT) break;
    }
  }
  spdlog::info("{}: draining (up to {} s)", name, drain_timeout_s);
  const auto state = (*server)->state();
  spdlog::info("draining {} in-flight requests ({} queued)", state.inflight_requests, state.queue_depth);
  (*server)->shutdown(std::chrono::milliseconds(static_cast<long>(drain_timeout_s * 1000)));
  spdlog::info("drained; exiting");
  return 0;
}
