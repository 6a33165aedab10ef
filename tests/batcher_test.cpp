// The dynamic batcher alone, on a manual clock: constructed cases for each rule, a property test over many
// seeds (every request is answered exactly once, batches are one group and at most max_batch, nothing is
// taken early, nothing live is dropped, order is kept), and lanes on threads draining it. No sleeps.
#include "i2p/service/batcher.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <map>
#include <random>
#include <set>
#include <thread>

namespace {

using i2p::service::BatcherOptions;
using i2p::service::BatchTicket;
using i2p::service::DropReason;
using i2p::service::SteadyTime;
using Batcher = i2p::service::Batcher<int>;
using us = std::chrono::microseconds;

const SteadyTime t0 = SteadyTime{} + std::chrono::hours(1);
int group_a = 0, group_b = 0;  // their addresses are the groups

BatchTicket ticket(const void* group, SteadyTime ready, SteadyTime deadline = SteadyTime::max(),
                   std::function<bool()> cancelled = {}) {
  return {group, ready, deadline, std::move(cancelled)};
}

TEST(Batcher, ALoneRequestWaitsForItsBatchUntilTheDelayThenGoes) {
  Batcher b(BatcherOptions{4, us(500)});
  EXPECT_TRUE(b.decide(t0).empty());
  EXPECT_FALSE(b.decide(t0).wake_at);  // nothing queued: nothing to wake for
  b.push(ticket(&group_a, t0), 1);
  auto d = b.decide(t0 + us(100));
  EXPECT_TRUE(d.empty());
  ASSERT_TRUE(d.wake_at);
  EXPECT_EQ(*d.wake_at, t0 + us(500));
  d = b.decide(t0 + us(500));
  EXPECT_EQ(d.batch, std::vector<int>{1});
  EXPECT_FALSE(d.more);
  EXPECT_EQ(b.size(), 0u);
}

TEST(Batcher, AFullBatchGoesAtOnceAndTheRestStaysForAnotherLane) {
  Batcher b(BatcherOptions{3, us(1'000'000)});
  for (int i = 0; i < 5; ++i) b.push(ticket(&group_a, t0), i);
  auto d = b.decide(t0);
  EXPECT_EQ(d.batch, (std::vector<int>{0, 1, 2}));
  EXPECT_TRUE(d.more);
  d = b.decide(t0);  // two left, fewer than max_batch: they wait
  EXPECT_TRUE(d.empty());
  d = b.decide(t0, /*flush=*/true);  // stopping: nothing waits to fill
  EXPECT_EQ(d.batch, (std::vector<int>{3, 4}));
}

TEST(Batcher, ZeroDelayTakesWhatIsThere) {
  Batcher b(BatcherOptions{8, us(0)});
  b.push(ticket(&group_a, t0), 7);
  EXPECT_EQ(b.decide(t0).batch, std::vector<int>{7});
}

TEST(Batcher, BatchesHoldOneGroupTheOldestFirst) {
  Batcher b(BatcherOptions{4, us(0)});
  b.push(ticket(&group_a, t0), 1);
  b.push(ticket(&group_b, t0), 2);
  b.push(ticket(&group_a, t0), 3);
  auto d = b.decide(t0);
  EXPECT_EQ(d.batch, (std::vector<int>{1, 3}));
  EXPECT_TRUE(d.more);
  EXPECT_EQ(b.decide(t0).batch, std::vector<int>{2});
}

TEST(Batcher, ExpiredAndCancelledRequestsAreDroppedNotComputed) {
  Batcher b(BatcherOptions{2, us(0)});
  b.push(ticket(&group_a, t0, t0 + us(10)), 1);                             // deadline passed at t0 + 20 us
  b.push(ticket(&group_a, t0, SteadyTime::max(), [] { return true; }), 2);  // cancelled
  b.push(ticket(&group_a, t0, t0 + us(10), [] { return true; }), 3);        // both: the deadline is reported
  b.push(ticket(&group_a, t0), 4);
  b.push(ticket(&group_a, t0, t0 + us(1000), [] { return false; }), 5);
  b.push(ticket(&group_a, t0), 6);
  auto d = b.decide(t0 + us(20));
  // The dropped do not count against max_batch.
  EXPECT_EQ(d.batch, (std::vector<int>{4, 5}));
  ASSERT_EQ(d.dropped.size(), 3u);
  EXPECT_EQ(d.dropped[0], std::make_pair(1, DropReason::kDeadline));
  EXPECT_EQ(d.dropped[1], std::make_pair(2, DropReason::kCancelled));
  EXPECT_EQ(d.dropped[2], std::make_pair(3, DropReason::kDeadline));
  EXPECT_TRUE(d.more);
  EXPECT_EQ(b.decide(t0 + us(20)).batch, std::vector<int>{6});
}

// Random arrivals of two groups with deadlines and cancellations; a lane decides at random times. Checks
// every rule on every decision against a model of the queue.
TEST(Batcher, PropertiesHoldOverManySeeds) {
  for (unsigned seed = 1; seed <= 300; ++seed) {
    std::mt19937 rng(seed);
    const size_t max_batch = 1 + rng() % 6;
    const us delay(rng() % 3 == 0 ? 0 : static_cast<long>(rng() % 2000));
    Batcher b(BatcherOptions{max_batch, delay});
    struct Item {
      const void* group;
      SteadyTime ready, deadline;
      bool cancelled;
    };
    std::map<int, Item> queued;  // by push order
    std::set<int> answered;
    SteadyTime now = t0;
    int next_id = 0;
    const int total = 20 + static_cast<int>(rng() % 60);
    while (next_id < total || !queued.empty()) {
      now += us(rng() % 400);
      for (int k = static_cast<int>(rng() % 4); k > 0 && next_id < total; --k) {
        Item it{rng() % 2 ? &group_a : &group_b, now,
                rng() % 5 == 0 ? now + us(rng() % 1500) : SteadyTime::max(), rng() % 10 == 0};
        const bool c = it.cancelled;
        b.push(ticket(it.group, it.ready, it.deadline, [c] { return c; }), next_id);
        queued[next_id++] = it;
      }
      const bool flush = next_id >= total && rng() % 4 == 0;
      auto d = b.decide(now, flush);
      if (d.empty()) {
        if (queued.empty()) continue;
        // Waiting is only allowed while the oldest's delay runs and its group cannot fill a batch.
        const auto& front = queued.begin()->second;
        size_t same = 0;
        for (const auto& [id, it] : queued) same += it.group == front.group;
        ASSERT_FALSE(flush) << "seed " << seed;
        ASSERT_LT(now, front.ready + delay) << "seed " << seed;
        ASSERT_LT(same, max_batch) << "seed " << seed;
        ASSERT_EQ(*d.wake_at, front.ready + delay) << "seed " << seed;
        continue;
      }
      ASSERT_LE(d.batch.size(), max_batch) << "seed " << seed;
      const void* group = queued.at(!d.batch.empty() ? d.batch.front() : d.dropped.front().first).group;
      int last = -1;
      for (int id : d.batch) {
        const Item& it = queued.at(id);
        ASSERT_EQ(it.group, group) << "seed " << seed;
        ASSERT_TRUE(now < it.deadline && !it.cancelled)
            << "seed " << seed << ": a live request was computed late";
        ASSERT_GT(id, last) << "seed " << seed << ": order";
        last = id;
      }
      for (const auto& [id, why] : d.dropped) {
        const Item& it = queued.at(id);
        ASSERT_EQ(it.group, group) << "seed " << seed;
        ASSERT_EQ(why, now >= it.deadline ? DropReason::kDeadline : DropReason::kCancelled)
            << "seed " << seed;
        ASSERT_TRUE(now >= it.deadline || it.cancelled) << "seed " << seed << ": a live request was dropped";
      }
      // The batch is the group's oldest: no live request of the group older than its last one stays queued.
      for (int id : d.batch) ASSERT_TRUE(answered.insert(id).second) << "seed " << seed;
      for (const auto& [id, why] : d.dropped) ASSERT_TRUE(answered.insert(id).second) << "seed " << seed;
      for (int id : d.batch) queued.erase(id);
      for (const auto& [id, why] : d.dropped) queued.erase(id);
      for (const auto& [id, it] : queued)
        if (it.group == group) {
          ASSERT_GT(id, last) << "seed " << seed << ": an older request was skipped";
        }
      ASSERT_EQ(d.more, !queued.empty()) << "seed " << seed;
    }
    ASSERT_EQ(answered.size(), static_cast<size_t>(total)) << "seed " << seed;
  }
}

TEST(Batcher, LanesOnThreadsTakeEveryRequestOnceAndStopWhenDrained) {
  Batcher b(BatcherOptions{4, us(0)});
  std::atomic<int> taken{0};
  std::vector<std::set<int>> seen(3);
  std::vector<std::thread> lanes;
  for (int l = 0; l < 3; ++l)
    lanes.emplace_back([&, l] {
      while (auto d = b.next()) {
        EXPECT_TRUE(d->dropped.empty());
        EXPECT_LE(d->batch.size(), 4u);
        for (int id : d->batch) seen[static_cast<size_t>(l)].insert(id);
        taken += static_cast<int>(d->batch.size());
      }
    });
  std::vector<std::thread> producers;
  for (int p = 0; p < 2; ++p)
    producers.emplace_back([&, p] {
      for (int i = 0; i < 500; ++i)
        b.push(ticket(i % 3 ? &group_a : &group_b, std::chrono::steady_clock::now()), p * 1000 + i);
    });
  for (auto& t : producers) t.join();
  b.stop();  // lanes finish what is queued, then next() returns nothing
  for (auto& t : lanes) t.join();
  EXPECT_EQ(taken.load(), 1000);
  std::set<int> all;
  for (const auto& s : seen)
    for (int id : s) EXPECT_TRUE(all.insert(id).second) << id << " taken twice";
  EXPECT_EQ(all.size(), 1000u);
}

TEST(Batcher, StopReleasesALaneWaitingForABatchToFill) {
  Batcher b(BatcherOptions{8, us(3'600'000'000)});  // an hour: only stop() can end the wait
  b.push(ticket(&group_a, std::chrono::steady_clock::now()), 1);
  std::optional<Batcher::Decision> got;
  std::thread lane([&] { got = b.next(); });
  b.stop();
  lane.join();
  ASSERT_TRUE(got);
  EXPECT_EQ(got->batch, std::vector<int>{1});
  EXPECT_FALSE(b.next());
}

}  // namespace
