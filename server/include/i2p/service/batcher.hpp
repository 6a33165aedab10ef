// The dynamic batcher (Triton's dynamic_batch_scheduler, without its priority levels): prepared requests wait
// here for an execution lane. A free lane takes the oldest request and waits until max_batch requests of the
// same group (engine) are queued or the oldest has waited max_delay, whichever is first; while every lane is
// busy the queue simply grows, so the next free lane takes a full batch at once. A request whose deadline has
// passed or whose call was cancelled is handed back as dropped when its batch is formed, never computed.
//
// No gRPC types: a request's deadline is a time point on the batcher's clock and its cancellation a callable.
// The clock is injectable: decide() is the whole policy as a function of the time, so unit tests drive it
// with a manual clock and no sleeps; next() is the blocking loop a lane runs on the real clock.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

namespace i2p::service {

using SteadyTime = std::chrono::steady_clock::time_point;

// What the batcher reads of a request.
struct BatchTicket {
  const void* group = nullptr;              // requests batch only with their own group (the engine)
  SteadyTime ready{};                       // when it joined the queue
  SteadyTime deadline = SteadyTime::max();  // max() = none
  std::function<bool()> cancelled;          // empty = cannot be cancelled
};

enum class DropReason { kDeadline, kCancelled };

struct BatcherOptions {
  std::size_t max_batch = 8;
  std::chrono::microseconds max_delay{0};
};

template <class T>
class Batcher {
 public:
  using Now = std::function<SteadyTime()>;

  // What a lane does next.
  struct Decision {
    std::vector<T> batch;                           // to compute together (one group, <= max_batch)
    std::vector<std::pair<T, DropReason>> dropped;  // to answer without computing
    std::optional<SteadyTime> wake_at;              // nothing taken: decide again then (or on a push)
    bool more = false;                              // requests left for another lane
    bool empty() const { return batch.empty() && dropped.empty(); }
  };

  explicit Batcher(
      BatcherOptions options, Now now = [] { return std::chrono::steady_clock::now(); })
      : options_(options), now_(std::move(now)) {
    if (options_.max_batch == 0) options_.max_batch = 1;
  }

  void push(BatchTicket ticket, T item) {
    {
      std::lock_guard lock(mutex_);
      queue_.push_back({std::move(ticket), std::move(item)});
    }
    cv_.notify_one();
  }

  // The policy at time `now`: take a batch (and drop the expired among it) or say when to look again. With
  // `flush` (stopping) nothing waits for its batch to fill.
  Decision decide(SteadyTime now, bool flush = false) {
    std::lock_guard lock(mutex_);
    return decide_locked(now, flush || stopping_);
  }

  // Blocks until a decision takes or drops something; nothing once stop() was called and the queue is empty.
  // Wakes another lane when requests are left.
  std::optional<Decision> next() {
    std::unique_lock lock(mutex_);
    for (;;) {
      if (queue_.empty()) {
        if (stopping_) return std::nullopt;
        cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
        continue;
      }
      Decision d = decide_locked(now_(), stopping_);
      if (!d.empty()) {
        lock.unlock();
        if (d.more) cv_.notify_one();
        return d;
      }
      cv_.wait_until(lock, *d.wake_at);
    }
  }

  // Lanes finish what is queued without waiting for batches to fill, then next() returns nothing.
  void stop() {
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    cv_.notify_all();
  }

  std::size_t size() const {
    std::lock_guard lock(mutex_);
    return queue_.size();
  }

 private:
  struct Entry {
    BatchTicket ticket;
    T item;
  };

  Decision decide_locked(SteadyTime now, bool flush) {
    Decision d;
    if (queue_.empty()) return d;
    const void* group = queue_.front().ticket.group;
    const SteadyTime flush_at = queue_.front().ticket.ready + options_.max_delay;
    if (!flush && now < flush_at) {
      std::size_t same = 0;
      for (const auto& e : queue_) same += e.ticket.group == group;
      if (same < options_.max_batch) {
        d.wake_at = flush_at;
        return d;
      }
    }
    for (auto it = queue_.begin(); it != queue_.end() && d.batch.size() < options_.max_batch;) {
      if (it->ticket.group != group) {
        ++it;
        continue;
      }
      // The deadline first: a call whose deadline passed is also reported cancelled.
      if (now >= it->ticket.deadline)
        d.dropped.emplace_back(std::move(it->item), DropReason::kDeadline);
      else if (it->ticket.cancelled && it->ticket.cancelled())
        d.dropped.emplace_back(std::move(it->item), DropReason::kCancelled);
      else
        d.batch.push_back(std::move(it->item));
      it = queue_.erase(it);
    }
    d.more = !queue_.empty();
    return d;
  }

  BatcherOptions options_;
  Now now_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Entry> queue_;
  bool stopping_ = false;
};

}  // namespace i2p::service
