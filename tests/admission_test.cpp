// Admission by deadline: the wait estimator alone (constructed timings), then through the server (a held
// engine, a queue, a deadline shorter than the predicted wait).
#include "i2p/service/admission.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "service_harness.hpp"

namespace {

using namespace i2p;
using namespace i2p_service_test;
using ::testing::HasSubstr;

TEST(WaitEstimator, PredictsTheQueueAheadFromTheBatchesRun) {
  service::WaitEstimator w(0.5);
  EXPECT_FALSE(w.predicted_s(3, 1));  // nothing observed: no prediction, nothing refused
  w.observe(0.8, 8);                  // 0.1 s per request
  EXPECT_DOUBLE_EQ(*w.per_request_s(), 0.1);
  EXPECT_DOUBLE_EQ(*w.predicted_s(0, 1), 0.0);  // nothing ahead: never a wait
  EXPECT_DOUBLE_EQ(*w.predicted_s(4, 1), 0.4);
  EXPECT_DOUBLE_EQ(*w.predicted_s(4, 2), 0.2);  // two lanes share the queue
  w.observe(0.3, 1);                            // the mean moves halfway to 0.3
  EXPECT_DOUBLE_EQ(*w.per_request_s(), 0.2);
  w.observe(1.0, 0);  // empty batches and negative times are ignored
  w.observe(-1.0, 2);
  EXPECT_DOUBLE_EQ(*w.per_request_s(), 0.2);
}

TEST(ServiceAdmission, ADeadlineShorterThanThePredictedWaitIsRefusedAtOnce) {
  service::ServerOptions o;
  o.max_batch = 1;
  Harness h(o);
  h.engine->delay_ms_ = static_cast<int>(100 * time_scale());  // the test's times scale together
  v1::RegisterResponse resp;
  ASSERT_TRUE(h.call(request("seed"), &resp).ok());  // the estimate: ~100 ms a request
  h.engine->hold();
  std::vector<std::thread> callers;
  std::vector<grpc::Status> st(3);
  callers.emplace_back([&] { st[0] = h.call(request("running"), &resp); });
  ASSERT_TRUE(h.engine->wait_batches(2));  // "running" is in the lane
  v1::RegisterResponse r1, r2;
  callers.emplace_back([&] { st[1] = h.call(request("queued"), &r1); });
  for (int k = 0; k < polls(200) && h.server->state().queue_depth < 1; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_EQ(h.server->state().queue_depth, 1);
  const auto t0 = std::chrono::steady_clock::now();
  v1::RegisterResponse late;
  const auto refused = h.call(request("short-deadline"), &late, scaled(std::chrono::milliseconds(60)));
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAVAILABLE) << refused.error_message();
  EXPECT_THAT(refused.error_message(), HasSubstr("1 requests ahead"));
  EXPECT_THAT(refused.error_message(), HasSubstr("more than the"));
  EXPECT_LT(ms, 50 * time_scale());  // answered at once, not at the deadline
  callers.emplace_back(
      [&] { st[2] = h.call(request("long-deadline"), &r2, scaled(std::chrono::seconds(20))); });
  for (int k = 0; k < polls(200) && h.server->state().queue_depth < 2; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  h.engine->release();
  for (auto& t : callers) t.join();
  for (const auto& s : st) EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_FALSE(h.engine->computed("short-deadline"));
}

TEST(ServiceAdmission, CanBeTurnedOff) {
  service::ServerOptions o;
  o.max_batch = 1;
  o.admit_by_deadline = false;
  Harness h(o);
  h.engine->delay_ms_ = static_cast<int>(100 * time_scale());  // the test's times scale together
  v1::RegisterResponse resp;
  ASSERT_TRUE(h.call(request("seed"), &resp).ok());
  h.engine->hold();
  std::thread running([&] { (void)h.call(request("running"), &resp); });
  ASSERT_TRUE(h.engine->wait_batches(2));
  v1::RegisterResponse r1;
  std::thread queued([&] { (void)h.call(request("queued"), &r1); });
  for (int k = 0; k < polls(200) && h.server->state().queue_depth < 1; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  v1::RegisterResponse late;
  const auto st = h.call(request("short-deadline"), &late, scaled(std::chrono::milliseconds(60)));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED)
      << st.error_message();  // waited, then expired
  h.engine->release();
  running.join();
  queued.join();
}

}  // namespace
