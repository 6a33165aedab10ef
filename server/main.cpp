// i2p-server: the registration service. Flags, or the same keys in a config file (--config, INI/TOML as
// CLI11 reads them: `max-batch = 8`). SIGTERM / SIGINT drain: health NOT_SERVING at once while calls are
// still accepted for --drain-grace-s (a second signal ends the grace), then no new calls, queued and running
// requests finished (cancelled after --drain-timeout-s), exit 0. SIGHUP re-reads --auth-tokens.
#include <prometheus/exposer.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <csignal>
#include <iostream>

#include "i2p/api/allocator.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/service/command_line.hpp"
#include "i2p/service/server.hpp"

int main(int argc, char** argv) {
  using namespace i2p;
  auto parsed = service::parse_server_command_line(argc, argv);
  if (!parsed.config) {
    (parsed.exit_code == 0 ? std::cout : std::cerr) << parsed.output;
    return parsed.exit_code;
  }
  service::ServerCommandLine& cl = *parsed.config;
  service::ServerOptions& o = cl.options;
  const std::string& metrics_listen = cl.metrics_listen;
  std::vector<std::string>& engine_list = cl.engines;
  const std::vector<std::string>& geometric_settings = cl.geometric_settings;
  const double drain_timeout_s = cl.drain_timeout_s;
  const std::string tls_cert = o.tls_cert.string(), tls_client_ca = o.tls_client_ca.string(),
                    auth_tokens = o.auth_tokens.string();
  std::signal(SIGPIPE, SIG_IGN);  // a peer (Redis, a client) going away must be an error, not the end
  i2p::api::tune_allocator_for_large_messages();
  spdlog::set_level(spdlog::level::from_str(cl.log_level));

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
  const bool serves_geometric =
      std::find(engine_list.begin(), engine_list.end(), "geometric") != engine_list.end();
  if (!geometric_settings.empty() && !serves_geometric) {
    std::string served;
    for (const auto& n : engine_list) served += (served.empty() ? "" : ",") + n;
    spdlog::error(
        "configuration: --geometric-setting given, but the geometric engine is not served (engines: {})",
        served);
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
    std::string text =
        engines::geometric_settings_text(engines::parse_geometric_settings(geometric_settings).value());
    std::replace(text.begin(), text.end(), '\n', ';');
    spdlog::info("geometric engine settings (effective, {} overridden): {}", geometric_settings.size(), text);
  }

  std::string loaded;
  for (const auto& [name, e] : engines) loaded += (loaded.empty() ? "" : ",") + name;
  spdlog::info(
      "i2p-server {} configuration: listen={} metrics-listen={} engine={} engines={} checkpoint='{}' "
      "device={} "
      "max-batch={} max-queue-delay-us={} max-queue={} lanes={} prepare-workers={} depth-cache-mb={} "
      "depth-cache='{}' depth-dir='{}' "
      "depth-dir-confidence-kind={} max-message-mb={} drain-timeout-s={} drain-grace-s={} input={}x{} "
      "image-scale={} "
      "points={} voxel-m={} tls={} client-certificates={} auth-tokens='{}' max-inflight-per-caller={}",
      service::build_version(), o.listen, metrics_listen, o.default_engine, loaded, o.checkpoint, o.device,
      o.max_batch, o.max_queue_delay_us, o.max_queue, o.lanes, o.prepare_workers,
      static_cast<double>(o.depth_cache_bytes) / (1 << 20), o.depth_cache_remote, o.depth_dir.string(),
      cl.depth_dir_kind, static_cast<double>(o.max_message_bytes) / (1 << 20), drain_timeout_s,
      o.drain_grace_s, o.protocol.crop_width, o.protocol.crop_height, o.protocol.image_scale,
      o.protocol.num_points, o.protocol.voxel_m, !tls_cert.empty(), !tls_client_ca.empty(), auth_tokens,
      o.max_inflight_per_caller);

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
    spdlog::info("metrics on {} (port {}), path /metrics", metrics_listen,
                 exposer->GetListeningPorts().at(0));
  }

  auto server = service::Server::start(o, std::move(engines), metrics);
  if (!server) {
    spdlog::error("start-up failed: {}", server.error().message);
    return 1;
  }
  spdlog::info("serving i2p.v1.Registration on port {} (health SERVING), {}{}", (*server)->port(),
               tls_cert.empty()        ? "plaintext"
               : tls_client_ca.empty() ? "TLS"
                                       : "TLS with client certificates",
               auth_tokens.empty() ? "" : ", bearer tokens");
  if ((*server)->health_port() != 0)
    spdlog::info("health probes (plaintext, grpc.health.v1 Check only) on port {}", (*server)->health_port());
  if (tls_cert.empty() && o.listen.rfind("127.", 0) != 0 && o.listen.rfind("localhost", 0) != 0)
    spdlog::warn(
        "listening on {} in plaintext: anyone who reaches the port can use it (see --tls-cert, "
        "--auth-tokens)",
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
    spdlog::info("{} received: health NOT_SERVING, still accepting calls for {} s (a second signal skips it)",
                 name, o.drain_grace_s);
    const auto grace = std::chrono::duration<double>(o.drain_grace_s);
    const auto until =
        std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::nanoseconds>(grace);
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
