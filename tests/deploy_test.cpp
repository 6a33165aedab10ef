// The deployment files checked against the server, not by eye: the Grafana dashboard is valid dashboard JSON
// whose expressions use only metrics the server exports (and Prometheus, scraping a real server under load,
// returns data for every one of them); compose, Kubernetes, the ConfigMap and the Dockerfile agree on ports,
// probes, config and runtime packages.
#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "i2p/engines/engine.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/service/server.hpp"
#include "i2p/tools/http.hpp"

namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

const fs::path kRepo = I2P_SOURCE_DIR;
const fs::path kDeploy = kRepo / "deploy";

std::string slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

nlohmann::json dashboard() {
  return nlohmann::json::parse(slurp(kDeploy / "grafana" / "i2p-dashboard.json"));
}

std::vector<std::string> expressions(const nlohmann::json& d) {
  std::vector<std::string> out;
  for (const auto& p : d["panels"])
    for (const auto& t : p["targets"]) out.push_back(t["expr"].get<std::string>());
  return out;
}

// Metric names an expression refers to, histogram suffixes removed.
std::set<std::string> metric_names(const std::string& expr) {
  static const std::regex re(R"(\b((?:i2p|process)_[a-z0-9_]+))");
  std::set<std::string> out;
  for (auto it = std::sregex_iterator(expr.begin(), expr.end(), re); it != std::sregex_iterator(); ++it) {
    std::string n = (*it)[1];
    for (const char* suffix : {"_bucket", "_sum", "_count"})
      if (n.size() > std::strlen(suffix) &&
          n.compare(n.size() - std::strlen(suffix), std::string::npos, suffix) == 0 &&
          n.find("_total") == std::string::npos)
        n.resize(n.size() - std::strlen(suffix));
    out.insert(n);
  }
  return out;
}

// Exported only by replicas with CUDA lanes, which this build has not (the dashboard's GPU panel).
const std::string kGpuMetric = "i2p_gpu_memory_used_bytes";

// Names in a running server's /metrics, with a shared tier configured so its metrics appear too.
std::set<std::string> exported_names() {
  i2p::service::ServerOptions o;
  o.listen = "127.0.0.1:0";
  o.default_engine = "identity";
  o.warm_up = false;
  o.depth_cache_remote = "redis://127.0.0.1:1";  // unreachable: the metrics exist all the same
  auto metrics = std::make_shared<i2p::service::Metrics>();
  i2p::service::EngineMap engines;
  engines["identity"] =
      std::shared_ptr<const i2p::engines::Engine>(i2p::engines::make_engine("identity", {}).value());
  auto server = i2p::service::Server::start(o, engines, metrics);
  EXPECT_TRUE(server.ok());
  // Every method/stage/histogram family is registered up front; request counters appear with the first call.
  metrics->request_done("Register", "OK", 0.01);
  metrics->result("identity", true, 0.8, 0.015);
  metrics->result("identity", false, 0.5, 0.015, "prior_disagrees");
  std::set<std::string> names;
  std::istringstream text(metrics->text());
  for (std::string line; std::getline(text, line);)
    if (line.rfind("# TYPE ", 0) == 0) names.insert(line.substr(7, line.find(' ', 7) - 7));
  return names;
}

TEST(Dashboard, IsGrafanaDashboardJsonWithTheSchemaFields) {
  const auto d = dashboard();
  for (const char* k : {"uid", "title", "schemaVersion", "panels", "time", "templating"})
    EXPECT_TRUE(d.contains(k)) << k;
  EXPECT_GE(d["schemaVersion"].get<int>(), 30);
  std::set<int> ids;
  for (const auto& p : d["panels"]) {
    for (const char* k : {"id", "type", "title", "gridPos", "datasource", "targets"})
      EXPECT_TRUE(p.contains(k)) << k;
    EXPECT_TRUE(ids.insert(p["id"].get<int>()).second) << "duplicate panel id";
    for (const char* k : {"x", "y", "w", "h"}) EXPECT_TRUE(p["gridPos"].contains(k));
    EXPECT_LE(p["gridPos"]["x"].get<int>() + p["gridPos"]["w"].get<int>(), 24);
    ASSERT_FALSE(p["targets"].empty()) << p["title"];
    for (const auto& t : p["targets"]) {
      EXPECT_TRUE(t.contains("refId"));
      EXPECT_FALSE(t["expr"].get<std::string>().empty());
    }
  }
  // The datasource variable defaults to the provisioned datasource's uid.
  const auto ds = YAML::LoadFile((kDeploy / "grafana/provisioning/datasources/prometheus.yml").string());
  EXPECT_EQ(d["templating"]["list"][0]["current"]["value"].get<std::string>(),
            ds["datasources"][0]["uid"].as<std::string>());
}

// The pixel-noise panel's line is the geometric engine's smoothing threshold: the value is the setting's
// default (a copy the JSON cannot avoid; this test keeps the two one).
TEST(Dashboard, PixelNoiseLineIsTheEnginesSmoothingThreshold) {
  bool found = false;
  const auto d = dashboard();
  for (const auto& p : d["panels"])
    if (p.value("title", "").rfind("Prior pixel noise", 0) == 0) {
      found = true;
      const auto& steps = p["fieldConfig"]["defaults"]["thresholds"]["steps"];
      ASSERT_EQ(steps.size(), 2u);
      EXPECT_DOUBLE_EQ(steps[1]["value"].get<double>(),
                       i2p::engines::GeometricSettings{}.lift_smooth_above_noise);
    }
  EXPECT_TRUE(found);
}

TEST(Dashboard, UsesOnlyExportedMetricsAndCoversTheOperatorsList) {
  const auto exported = exported_names();
  ASSERT_GT(exported.size(), 10u);
  std::set<std::string> used;
  for (const auto& e : expressions(dashboard()))
    for (const auto& n : metric_names(e)) {
      used.insert(n);
      if (n != kGpuMetric) {
        EXPECT_TRUE(exported.count(n)) << n << " in " << e << " is not exported by the server";
      }
    }
  for (const char* n : {"i2p_requests_total",
                        "i2p_request_duration_seconds",
                        "i2p_queue_duration_seconds",
                        "i2p_stage_duration_seconds",
                        "i2p_batch_size",
                        "i2p_queue_depth",
                        "i2p_inflight_requests",
                        "i2p_depth_cache_lookups_total",
                        "i2p_depth_cache_evictions_total",
                        "i2p_depth_cache_bytes",
                        "i2p_depth_cache_capacity_bytes",
                        "process_resident_memory_bytes",
                        "i2p_gpu_memory_used_bytes",
                        "i2p_depth_cache_remote_lookups_total",
                        "i2p_depth_cache_remote_errors_total",
                        "i2p_depth_cache_remote_up",
                        "i2p_results_total",
                        "i2p_uncertain_total",
                        "i2p_prior_agreement",
                        "i2p_prior_pixel_noise"})
    EXPECT_TRUE(used.count(n)) << "no panel shows " << n;
}

// ------------------------------------------------------------------------------------------ compose, k8s

const std::string kServerIni = slurp(kDeploy / "config" / "server.ini");

double ini_number(const std::string& key) {
  const std::regex re("(^|\\n)" + key + "\\s*=\\s*([0-9.]+)");
  std::smatch m;
  if (!std::regex_search(kServerIni, m, re)) return -1;
  return std::stod(m[2]);
}

std::string joined(const YAML::Node& seq) {
  std::string s;
  for (const auto& x : seq) s += x.as<std::string>() + " ";
  return s;
}

TEST(Compose, ServerRedisPrometheusGrafanaAgreeWithTheServer) {
  const auto c = YAML::LoadFile((kDeploy / "compose/docker-compose.yml").string());
  for (const char* s : {"i2p-server", "redis", "prometheus", "grafana"}) ASSERT_TRUE(c["services"][s]) << s;
  const auto srv = c["services"]["i2p-server"];
  const std::string cmd = joined(srv["command"]);
  EXPECT_THAT(cmd, HasSubstr("--listen 0.0.0.0:50051"));
  EXPECT_THAT(cmd, HasSubstr("--metrics-listen 0.0.0.0:8002"));
  EXPECT_THAT(cmd, HasSubstr("--depth-cache redis://redis:6379"));
  EXPECT_THAT(cmd, HasSubstr("--config /etc/i2p/server.ini"));
  EXPECT_THAT(joined(srv["ports"]), HasSubstr("50051:50051"));
  EXPECT_THAT(joined(srv["ports"]), HasSubstr("8002:8002"));
  EXPECT_GT(std::stod(srv["stop_grace_period"].as<std::string>()),
            ini_number("drain-grace-s") + ini_number("drain-timeout-s"));
  // Every mounted file exists in the repository (paths are relative to the compose file).
  for (const auto& svc : c["services"])
    for (const auto& v : svc.second["volumes"]) {
      const std::string src = v.as<std::string>().substr(0, v.as<std::string>().find(':'));
      EXPECT_TRUE(fs::exists(kDeploy / "compose" / src)) << src;
    }
  const auto prom = YAML::LoadFile((kDeploy / "compose/prometheus.yml").string());
  EXPECT_EQ(prom["scrape_configs"][0]["static_configs"][0]["targets"][0].as<std::string>(),
            "i2p-server:8002");
  EXPECT_EQ(prom["scrape_configs"][0]["metrics_path"].as<std::string>(), "/metrics");
}

// The TLS overlay keeps the base command and adds TLS, tokens and the probe port; its certificates come from
// tools/dev-certs.sh into a folder git ignores.
TEST(Compose, TlsOverlayAddsTlsTokensAndTheProbePort) {
  const auto base = YAML::LoadFile((kDeploy / "compose/docker-compose.yml").string());
  const auto tls = YAML::LoadFile((kDeploy / "compose/docker-compose.tls.yml").string());
  const std::string cmd = joined(tls["services"]["i2p-server"]["command"]);
  EXPECT_EQ(cmd.rfind(joined(base["services"]["i2p-server"]["command"]), 0), 0u) << cmd;
  for (const char* flag : {"--tls-cert /etc/i2p/tls/server.pem", "--tls-key /etc/i2p/tls/server.key",
                           "--auth-tokens /etc/i2p/tls/tokens", "--health-listen 0.0.0.0:8081"})
    EXPECT_THAT(cmd, HasSubstr(flag));
  EXPECT_EQ(joined(tls["services"]["i2p-server"]["volumes"]), "./certs:/etc/i2p/tls:ro ");
  EXPECT_THAT(slurp(kRepo / ".gitignore"), HasSubstr("/deploy/compose/certs/"));
  EXPECT_THAT(slurp(kRepo / "tools/dev-certs.sh"), HasSubstr("server.pem"));
}

std::vector<YAML::Node> k8s_documents() {
  std::vector<YAML::Node> docs;
  for (const auto& f : fs::directory_iterator(kDeploy / "k8s"))
    if (f.path().extension() == ".yaml" && f.path().filename() != "kustomization.yaml")
      for (auto& d : YAML::LoadAllFromFile(f.path().string())) docs.push_back(d);
  return docs;
}

YAML::Node find(const std::vector<YAML::Node>& docs, const std::string& kind, const std::string& name) {
  for (const auto& d : docs)
    if (d["kind"].as<std::string>() == kind && d["metadata"]["name"].as<std::string>() == name) return d;
  return {};
}

TEST(Kubernetes, DeploymentsProbesServiceAutoscalerAndMonitorAgree) {
  const auto docs = k8s_documents();
  for (const char* name : {"i2p-server", "i2p-server-gpu"}) {
    const auto dep = find(docs, "Deployment", name);
    ASSERT_TRUE(dep) << name;
    const auto pod = dep["spec"]["template"];
    const auto ctr = pod["spec"]["containers"][0];
    std::map<std::string, int> ports;
    for (const auto& p : ctr["ports"]) ports[p["name"].as<std::string>()] = p["containerPort"].as<int>();
    EXPECT_EQ(ports["grpc"], 50051) << name;
    EXPECT_EQ(ports["metrics"], 8002) << name;
    const std::string args = joined(ctr["args"]);
    EXPECT_THAT(args, HasSubstr("--listen 0.0.0.0:50051"));
    EXPECT_THAT(args, HasSubstr("--metrics-listen 0.0.0.0:8002"));
    EXPECT_THAT(args, HasSubstr("--config /etc/i2p/server.ini"));
    // TLS only with tokens, from Secrets; the probes reach grpc.health.v1 on the plaintext health port.
    EXPECT_EQ(ports["health"], 8081) << name;
    EXPECT_THAT(args, HasSubstr("--health-listen 0.0.0.0:8081"));
    EXPECT_THAT(args, HasSubstr("--tls-cert /etc/i2p/tls/tls.crt --tls-key /etc/i2p/tls/tls.key"));
    EXPECT_THAT(args, HasSubstr("--auth-tokens /etc/i2p/auth/tokens"));
    for (const char* probe : {"readinessProbe", "livenessProbe", "startupProbe"})
      EXPECT_EQ(ctr[probe]["grpc"]["port"].as<int>(), 8081) << name << " " << probe;  // grpc.health.v1
    std::map<std::string, std::string> mounts, secrets;
    for (const auto& m : ctr["volumeMounts"])
      mounts[m["name"].as<std::string>()] = m["mountPath"].as<std::string>();
    for (const auto& v : pod["spec"]["volumes"])
      if (v["secret"]) secrets[v["name"].as<std::string>()] = v["secret"]["secretName"].as<std::string>();
    EXPECT_EQ(mounts["tls"], "/etc/i2p/tls");
    EXPECT_EQ(mounts["auth"], "/etc/i2p/auth");
    EXPECT_EQ(secrets["tls"], "i2p-server-tls");
    EXPECT_EQ(secrets["auth"], "i2p-server-tokens");
    EXPECT_EQ(pod["metadata"]["annotations"]["prometheus.io/port"].as<std::string>(), "8002");
    // The grace period covers the preStop pause plus the server's whole drain.
    const double pre_stop = std::stod(ctr["lifecycle"]["preStop"]["exec"]["command"][1].as<std::string>());
    EXPECT_GE(pod["spec"]["terminationGracePeriodSeconds"].as<double>(),
              pre_stop + ini_number("drain-grace-s") + ini_number("drain-timeout-s") + 5);
    for (const char* r : {"requests", "limits"}) {
      EXPECT_TRUE(ctr["resources"][r]["cpu"]) << name;
      EXPECT_TRUE(ctr["resources"][r]["memory"]) << name;
    }
    EXPECT_EQ(pod["spec"]["volumes"][0]["configMap"]["name"].as<std::string>(), "i2p-server-config");
  }
  const auto gpu = find(docs, "Deployment", "i2p-server-gpu")["spec"]["template"]["spec"]["containers"][0];
  EXPECT_EQ(gpu["resources"]["limits"]["nvidia.com/gpu"].as<int>(), 1);
  EXPECT_THAT(joined(gpu["args"]), HasSubstr("--device cuda:0"));

  const auto svc = find(docs, "Service", "i2p-server");
  ASSERT_TRUE(svc);
  EXPECT_EQ(svc["spec"]["clusterIP"].as<std::string>(), "None");  // headless: client-side round robin
  std::set<std::string> targets;
  for (const auto& p : svc["spec"]["ports"]) targets.insert(p["targetPort"].as<std::string>());
  EXPECT_EQ(targets, (std::set<std::string>{"grpc", "metrics"}));

  const auto hpa = find(docs, "HorizontalPodAutoscaler", "i2p-server");
  ASSERT_TRUE(hpa);
  EXPECT_EQ(hpa["spec"]["scaleTargetRef"]["name"].as<std::string>(), "i2p-server");
  EXPECT_GE(hpa["spec"]["maxReplicas"].as<int>(), hpa["spec"]["minReplicas"].as<int>());

  const auto pm = find(docs, "PodMonitor", "i2p-server");
  ASSERT_TRUE(pm);
  EXPECT_EQ(pm["spec"]["podMetricsEndpoints"][0]["port"].as<std::string>(), "metrics");
  EXPECT_EQ(pm["spec"]["podMetricsEndpoints"][0]["path"].as<std::string>(), "/metrics");

  const auto cm = find(docs, "ConfigMap", "i2p-server-config");
  ASSERT_TRUE(cm);
  EXPECT_EQ(cm["data"]["server.ini"].as<std::string>(), kServerIni);  // the same text as compose mounts

  const auto redis = find(docs, "Service", "i2p-redis");
  ASSERT_TRUE(redis);
  EXPECT_EQ(redis["spec"]["ports"][0]["port"].as<int>(), 6379);

  const auto kust = YAML::LoadFile((kDeploy / "k8s/kustomization.yaml").string());
  for (const auto& r : kust["resources"]) EXPECT_TRUE(fs::exists(kDeploy / "k8s" / r.as<std::string>())) << r;
}

// ------------------------------------------------------------------------------------------ processes

std::string run(const std::string& cmd) {
  std::string out;
  if (FILE* p = popen(cmd.c_str(), "r")) {
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    pclose(p);
  }
  return out;
}

TEST(Dockerfile, RuntimePackagesCoverEveryLibraryTheProgramsLoad) {
  if (run("command -v dpkg-query readelf").empty()) GTEST_SKIP() << "needs dpkg-query and readelf (Debian)";
  if (std::string(I2P_TRAIN_BINARY).empty())
    GTEST_SKIP() << "built with I2P_WITH_MODEL=OFF: the image's programs are not all built here";
  const std::string dockerfile = slurp(kRepo / "Dockerfile");
  const auto runtime = dockerfile.substr(dockerfile.find("AS runtime"));
  const auto install = runtime.substr(runtime.find("apt-get install"),
                                      runtime.find("rm -rf") - runtime.find("apt-get install"));
  std::set<std::string> listed;
  {
    static const std::regex pkg(R"(\b(lib[a-z0-9.+-]+))");
    for (auto it = std::sregex_iterator(install.begin(), install.end(), pkg); it != std::sregex_iterator();
         ++it)
      listed.insert((*it)[1]);
  }
  // Everything apt installs with them: the listed packages and their Depends, recursively (one dpkg-query for
  // every installed package, then a walk in memory).
  std::map<std::string, std::string> depends;
  {
    std::istringstream all(run("dpkg-query -W -f='${Package}\\t${Depends},${Pre-Depends}\\n'"));
    for (std::string line; std::getline(all, line);) {
      const auto tab = line.find('\t');
      if (tab != std::string::npos) depends[line.substr(0, tab)] += line.substr(tab + 1) + ",";
    }
  }
  std::set<std::string> closure = {"libc6", "libstdc++6", "libgcc-s1"};  // in debian:bookworm-slim already
  std::vector<std::string> todo(listed.begin(), listed.end());
  while (!todo.empty()) {
    const std::string p = todo.back();
    todo.pop_back();
    if (!closure.insert(p).second && !listed.count(p)) continue;
    const std::string& deps = depends[p];
    static const std::regex dep(R"((?:^|[,|])\s*([a-z0-9][a-z0-9.+-]*))");
    for (auto it = std::sregex_iterator(deps.begin(), deps.end(), dep); it != std::sregex_iterator(); ++it)
      if (!closure.count((*it)[1])) todo.push_back((*it)[1]);
  }
  // Every library the loader resolves for the programs (ldd: direct and indirect), and its package.
  std::map<std::string, std::string> library_of;  // dpkg's path -> the program that loads it
  for (const char* bin : {I2P_SERVER_BINARY, I2P_CLIENT_BINARY, I2P_NULL_SERVER_BINARY, I2P_EVAL_BINARY,
                          I2P_SYNTH_BINARY, I2P_TRAIN_BINARY}) {
    EXPECT_THAT(dockerfile, HasSubstr(fs::path(bin).filename().string())) << "not copied into the image";
    std::istringstream ldd(run(std::string("ldd ") + bin));
    for (std::string line; std::getline(ldd, line);) {
      const auto arrow = line.find("=> /");
      if (arrow == std::string::npos) continue;
      std::string real =
          fs::canonical(line.substr(arrow + 3, line.find(' ', arrow + 3) - arrow - 3)).string();
      if (real.rfind("/usr/", 0) != 0) real = "/usr" + real;  // merged /usr: dpkg knows the /usr path
      library_of.emplace(real, fs::path(bin).filename().string());
    }
  }
  std::string args;
  for (const auto& [path, bin] : library_of)
    args += " " + path + " " + path.substr(4);  // dpkg has one of the two
  std::map<std::string, std::string> owner;     // path -> package
  {
    std::istringstream out(run("dpkg -S" + args + " 2>/dev/null"));
    for (std::string line; std::getline(out, line);) {
      const auto colon = line.find(": /");
      if (colon == std::string::npos) continue;
      std::string pkg = line.substr(0, colon);
      pkg = pkg.substr(0, pkg.find(':'));  // "libfoo1:amd64" -> "libfoo1"
      owner[line.substr(colon + 2)] = pkg;
    }
  }
  for (const auto& [path, bin] : library_of) {
    auto it = owner.find(path);
    if (it == owner.end()) it = owner.find(path.substr(4));  // recorded without /usr
    ASSERT_NE(it, owner.end()) << path << " belongs to no package";
    EXPECT_TRUE(closure.count(it->second))
        << bin << " loads " << path << " from " << it->second << ", which the runtime stage does not install";
  }
  EXPECT_THAT(runtime, HasSubstr("EXPOSE 50051 8002"));
  EXPECT_THAT(runtime, HasSubstr("USER i2p"));
  EXPECT_THAT(runtime, HasSubstr("i2p-client\", \"health\""));
}

int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
  socklen_t len = sizeof addr;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  ::close(fd);
  return ntohs(addr.sin_port);
}

// A child process with its output in a file; killed (SIGTERM, then SIGKILL) when it goes out of scope.
class Child {
 public:
  Child(std::vector<std::string> argv, const fs::path& log) : log_(log) {
    pid_ = fork();
    if (pid_ == 0) {
      FILE* f = std::fopen(log.c_str(), "w");
      dup2(fileno(f), 1);
      dup2(fileno(f), 2);
      std::vector<char*> args;
      for (auto& a : argv) args.push_back(a.data());
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
  }
  ~Child() {
    if (pid_ <= 0) return;
    kill(pid_, SIGTERM);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    kill(pid_, SIGTERM);  // a second signal ends i2p-server's drain grace period
    for (int i = 0; i < 100 && waitpid(pid_, nullptr, WNOHANG) == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  std::string log() const { return slurp(log_); }
  bool wait_for(const std::string& text, std::chrono::seconds timeout) const {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      if (log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }

 private:
  pid_t pid_ = -1;
  fs::path log_;
};

std::string http_get(int port, const std::string& target) {
  return i2p::tools::http_get("127.0.0.1", port, target);
}
using i2p::tools::url_encode;

TEST(Prometheus, EvaluatesEveryDashboardExpressionAgainstALoadedServer) {
  if (!fs::exists("/usr/bin/prometheus"))
    GTEST_SKIP() << "Debian's prometheus is not installed (make deps installs it)";
  const bool with_redis = fs::exists("/usr/bin/redis-server");
  const fs::path work = fs::temp_directory_path() / ("i2p_prom_" + std::to_string(getpid()));
  fs::create_directories(work);
  std::unique_ptr<Child> redis;
  std::vector<std::string> server_args = {I2P_SERVER_BINARY,
                                          "--config",
                                          (kDeploy / "config/server.ini").string(),
                                          "--listen",
                                          "127.0.0.1:0",
                                          "--metrics-listen",
                                          "127.0.0.1:0",
                                          "--engine",
                                          "identity",
                                          "--engines",
                                          "identity,geometric",
                                          "--no-warm-up",
                                          "--depth-cache-mb",
                                          "2"};  // small: evictions happen
  if (with_redis) {
    const int rport = free_port();
    redis = std::make_unique<Child>(
        std::vector<std::string>{"/usr/bin/redis-server", "--port", std::to_string(rport), "--bind",
                                 "127.0.0.1", "--save", "", "--appendonly", "no"},
        work / "redis.log");
    ASSERT_TRUE(redis->wait_for("Ready to accept connections", std::chrono::seconds(10)));
    server_args.push_back("--depth-cache");
    server_args.push_back("redis://127.0.0.1:" + std::to_string(rport));
  }
  Child server(server_args, work / "server.log");
  ASSERT_TRUE(server.wait_for("health SERVING", std::chrono::seconds(30))) << server.log();
  const std::string log = server.log();
  EXPECT_THAT(log, HasSubstr("max-batch=8"));  // the deployments' config file was read
  EXPECT_THAT(log, HasSubstr("lanes=2"));
  std::smatch m;
  ASSERT_TRUE(std::regex_search(log, m, std::regex(R"(on port (\d+) \(health SERVING\))"))) << log;
  const std::string grpc_port = m[1];
  ASSERT_TRUE(std::regex_search(log, m, std::regex(R"(\(port (\d+)\), path /metrics)"))) << log;
  const std::string metrics_port = m[1];

  const int prom_port = free_port();
  std::ofstream(work / "prometheus.yml")
      << "global:\n  scrape_interval: 1s\nscrape_configs:\n  - job_name: i2p-server\n"
      << "    static_configs:\n      - targets: ['127.0.0.1:" << metrics_port << "']\n";
  Child prometheus({"/usr/bin/prometheus", "--config.file=" + (work / "prometheus.yml").string(),
                    "--storage.tsdb.path=" + (work / "tsdb").string(),
                    "--web.listen-address=127.0.0.1:" + std::to_string(prom_port)},
                   work / "prometheus.log");
  ASSERT_TRUE(prometheus.wait_for("Server is ready to receive web requests", std::chrono::seconds(30)))
      << prometheus.log();

  // A short load: uploads by key (so the shared tier is used), requests, and an error class.
  const std::string client = I2P_CLIENT_BINARY;
  const std::string server_addr = "127.0.0.1:" + grpc_port;
  run(client + " bench --server " + server_addr +
      " --engine identity --count 4 --concurrency 4 --duration 6 --depth-by-key >/dev/null 2>&1");
  run(client + " bench --server " + server_addr +
      " --engine identity --count 6 --concurrency 2 --duration 2 >/dev/null 2>&1");
  run(client + " register --server " + server_addr + " --synthetic 0 --engine nope >/dev/null 2>&1");
  // A few geometric results: the engine that reports the prior agreement (the quality panels).
  run(client + " bench --server " + server_addr +
      " --engine geometric --count 2 --concurrency 2 --duration 2 >/dev/null 2>&1");
  std::this_thread::sleep_for(std::chrono::seconds(3));  // a few more scrapes

  int checked = 0;
  for (const auto& expr : expressions(dashboard())) {
    if (metric_names(expr).count(kGpuMetric)) continue;  // no GPU lanes in this build
    if (!with_redis && expr.find("remote") != std::string::npos) continue;
    const std::string body = http_get(prom_port, "/api/v1/query?query=" + url_encode(expr));
    ASSERT_FALSE(body.empty()) << "no answer from Prometheus for " << expr;
    const auto j = nlohmann::json::parse(body);
    EXPECT_EQ(j["status"], "success") << expr << ": " << body;
    EXPECT_FALSE(j["data"]["result"].empty()) << "no data for " << expr;
    ++checked;
  }
  EXPECT_GE(checked, with_redis ? 20 : 17);
  std::error_code ec;
  fs::remove_all(work, ec);
}

}  // namespace
