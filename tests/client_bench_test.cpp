// The load generator behind `i2p-client bench` against a real server: unary calls and streams, with TLS and
// a token, every call answered and counted on both sides.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "service_harness.hpp"

namespace {

using namespace i2p;
using namespace i2p_service_test;
namespace fs = std::filesystem;

TEST(ClientBench, UnaryAndStreamCallsAreAllAnsweredAndCounted) {
  const fs::path tokens = fs::temp_directory_path() / ("i2p_bench_tokens_" + std::to_string(::getpid()));
  std::ofstream(tokens) << "bench bench-0123456789abcdef\n";
  service::ServerOptions o;
  o.auth_tokens = tokens;
  Harness h(o);
  std::vector<v1::RegisterRequest> requests = {request("b0", false), request("b1", false)};
  for (bool stream : {false, true}) {
    client::BenchOptions b;
    b.servers = {"127.0.0.1:" + std::to_string(h.server->port())};
    b.concurrency = 3;
    b.requests = 30;
    b.stream = stream;
    b.security.token = "bench-0123456789abcdef";
    auto report = client::run_bench(requests, b, {});
    ASSERT_TRUE(report.ok()) << report.error().message;
    EXPECT_EQ(report->requests, 30) << stream;
    EXPECT_EQ(report->ok, 30) << stream << " " << report->first_error;
    b.security.token = "wrong-0123456789abcdef";
    b.requests = 4;
    auto refused = client::run_bench(requests, b, {});
    ASSERT_TRUE(refused.ok());
    EXPECT_EQ(refused->ok, 0) << stream;
    EXPECT_EQ(refused->errors["UNAUTHENTICATED"], 4) << stream;
  }
  const std::string text = h.metrics->text();
  EXPECT_GE(metric_value(text, "i2p_requests_total{caller=\"bench\",code=\"OK\",method=\"Register\"}"), 30);
  EXPECT_GE(metric_value(text, "i2p_requests_total{caller=\"bench\",code=\"OK\",method=\"RegisterStream\"}"),
            30);
  fs::remove(tokens);
}

}  // namespace
