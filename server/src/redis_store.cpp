#include <hiredis/hiredis.h>
#include <spdlog/spdlog.h>

#include <cstring>
#include <regex>

#include "i2p/service/remote_store.hpp"

namespace i2p::service {

namespace {

constexpr char kMagic[4] = {'I', '2', 'P', 'D'};
constexpr std::uint32_t kVersion = 1;

struct Header {
  char magic[4];
  std::uint32_t version;
  std::int32_t source_width, source_height, width, height;
  std::uint32_t simulated;
};

timeval to_timeval(std::chrono::milliseconds ms) {
  return {static_cast<time_t>(ms.count() / 1000), static_cast<suseconds_t>((ms.count() % 1000) * 1000)};
}

class RedisStore final : public RemoteStore {
 public:
  RedisStore(std::string host, int port, int db, std::chrono::milliseconds timeout,
             std::chrono::milliseconds backoff, std::chrono::seconds ttl)
      : host_(std::move(host)), port_(port), db_(db), timeout_(timeout), backoff_(backoff), ttl_(ttl) {}
  ~RedisStore() override {
    if (ctx_) redisFree(ctx_);
  }

  std::optional<CachedPriorPtr> get(const std::string& key) override {
    std::lock_guard lock(mutex_);
    // GETEX refreshes the expiry of maps in use (Redis >= 6.2); plain GET when entries never expire.
    redisReply* reply = command_locked(ttl_.count() > 0 ? "GETEX" : "GET", key, nullptr);
    if (!reply) return std::nullopt;
    std::optional<CachedPriorPtr> out;
    if (reply->type == REDIS_REPLY_STRING) {
      if (auto e = deserialize_prior(std::string(reply->str, reply->len)))
        out = std::make_shared<const CachedPrior>(std::move(*e));
    }
    freeReplyObject(reply);
    (out ? hits_ : misses_)++;
    return out;
  }

  void put(const std::string& key, const CachedPrior& entry) override {
    const std::string bytes = serialize_prior(entry);
    std::lock_guard lock(mutex_);
    if (redisReply* reply = command_locked("SET", key, &bytes)) {
      freeReplyObject(reply);
      ++puts_;
    }
  }

  // Lock-free: a scrape never waits behind a slow Redis operation.
  RemoteStoreStats stats() const override {
    RemoteStoreStats s;
    s.hits = hits_;
    s.misses = misses_;
    s.errors = errors_;
    s.puts = puts_;
    s.up = last_ok_;
    return s;
  }

  std::string describe() const override {
    return "redis://" + host_ + ":" + std::to_string(port_) + "/" + std::to_string(db_);
  }

 private:
  // A reply, or nullptr after an error (counted, logged once per outage, connection dropped, back-off
  // started). A connection that had been working and fails (Redis restarted, an idle connection dropped) is
  // replaced and the command tried once more before that counts as a failure.
  redisReply* command_locked(const char* verb, const std::string& key, const std::string* value) {
    const bool had_connection = ctx_ != nullptr;
    if (redisReply* r = attempt_locked(verb, key, value, /*report=*/!had_connection)) return r;
    return had_connection ? attempt_locked(verb, key, value, /*report=*/true) : nullptr;
  }

  redisReply* attempt_locked(const char* verb, const std::string& key, const std::string* value,
                             bool report) {
    if (!ctx_) {
      if (std::chrono::steady_clock::now() < retry_at_)
        return nullptr;  // backing off: skipped, not a failure
      if (!connect_locked()) return fail_locked("connect", report);
    }
    void* r = nullptr;
    if (value == nullptr && std::strcmp(verb, "GETEX") == 0) {
      r = redisCommand(ctx_, "GETEX %b EX %lld", key.data(), key.size(),
                       static_cast<long long>(ttl_.count()));
    } else if (value == nullptr) {
      r = redisCommand(ctx_, "%s %b", verb, key.data(), key.size());
    } else if (ttl_.count() > 0) {
      r = redisCommand(ctx_, "%s %b %b EX %lld", verb, key.data(), key.size(), value->data(), value->size(),
                       static_cast<long long>(ttl_.count()));
    } else {
      r = redisCommand(ctx_, "%s %b %b", verb, key.data(), key.size(), value->data(), value->size());
    }
    auto* reply = static_cast<redisReply*>(r);
    if (!reply) return fail_locked(verb, report);
    if (reply->type == REDIS_REPLY_ERROR) {
      const std::string msg(reply->str, reply->len);
      freeReplyObject(reply);
      return fail_locked(std::string(verb) + " (" + msg + ")", true);
    }
    last_ok_ = true;
    return reply;
  }

  bool connect_locked() {
    ctx_ = redisConnectWithTimeout(host_.c_str(), port_, to_timeval(timeout_));
    if (!ctx_ || ctx_->err) return false;
    redisSetTimeout(ctx_, to_timeval(timeout_));
    if (db_ != 0) {
      auto* r = static_cast<redisReply*>(redisCommand(ctx_, "SELECT %d", db_));
      const bool ok = r && r->type != REDIS_REPLY_ERROR;
      if (r) freeReplyObject(r);
      if (!ok) return false;
    }
    if (was_down_) {
      spdlog::info("depth cache: {} reachable again", describe());
      was_down_ = false;
    }
    return true;
  }

  // Drops the connection. Reported failures count, start the back-off and warn once per outage; unreported
  // ones (a stale connection about to be retried) only drop it.
  redisReply* fail_locked(const std::string& what, bool report) {
    const std::string reason = ctx_ && ctx_->errstr[0] ? ctx_->errstr : "no connection";
    if (ctx_) redisFree(ctx_);
    ctx_ = nullptr;
    if (!report) return nullptr;
    ++errors_;
    last_ok_ = false;
    retry_at_ = std::chrono::steady_clock::now() + backoff_;
    if (!was_down_) {
      spdlog::warn("depth cache: {} failed on {} ({}); serving from the local cache, retrying every {} ms",
                   describe(), what, reason, backoff_.count());
      was_down_ = true;
    }
    return nullptr;
  }

  const std::string host_;
  const int port_, db_;
  const std::chrono::milliseconds timeout_, backoff_;
  const std::chrono::seconds ttl_;
  mutable std::mutex mutex_;
  redisContext* ctx_ = nullptr;
  std::chrono::steady_clock::time_point retry_at_{};
  bool was_down_ = false;
  std::atomic<std::uint64_t> hits_{0}, misses_{0}, errors_{0}, puts_{0};
  std::atomic<bool> last_ok_{false};
};

}  // namespace

std::string serialize_prior(const CachedPrior& e) {
  Header h{};
  std::memcpy(h.magic, kMagic, 4);
  h.version = kVersion;
  h.source_width = e.source_width;
  h.source_height = e.source_height;
  h.width = e.prior.width();
  h.height = e.prior.height();
  h.simulated = e.prior.simulated ? 1 : 0;
  const size_t n = e.prior.depth_m.size() * sizeof(float);
  std::string out(sizeof h + 2 * n, '\0');
  std::memcpy(out.data(), &h, sizeof h);
  std::memcpy(out.data() + sizeof h, e.prior.depth_m.values.data(), n);
  std::memcpy(out.data() + sizeof h + n, e.prior.confidence.values.data(), n);
  return out;
}

std::optional<CachedPrior> deserialize_prior(const std::string& bytes) {
  Header h{};
  if (bytes.size() < sizeof h) return std::nullopt;
  std::memcpy(&h, bytes.data(), sizeof h);
  if (std::memcmp(h.magic, kMagic, 4) != 0 || h.version != kVersion) return std::nullopt;
  if (h.width <= 0 || h.height <= 0 || h.width > 16384 || h.height > 16384) return std::nullopt;
  const size_t n = static_cast<size_t>(h.width) * static_cast<size_t>(h.height);
  if (bytes.size() != sizeof h + 2 * n * sizeof(float)) return std::nullopt;
  CachedPrior e;
  e.source_width = h.source_width;
  e.source_height = h.source_height;
  e.prior.depth_m = data::GridF(h.width, h.height);
  e.prior.confidence = data::GridF(h.width, h.height);
  std::memcpy(e.prior.depth_m.values.data(), bytes.data() + sizeof h, n * sizeof(float));
  std::memcpy(e.prior.confidence.values.data(), bytes.data() + sizeof h + n * sizeof(float),
              n * sizeof(float));
  e.prior.simulated = h.simulated != 0;
  return e;
}

Result<std::unique_ptr<RemoteStore>> make_redis_store(const std::string& url,
                                                      std::chrono::milliseconds timeout,
                                                      std::chrono::milliseconds backoff,
                                                      std::chrono::seconds ttl) {
  static const std::regex re(R"(redis://([^:/]+)(?::(\d{1,5}))?(?:/(\d{1,4}))?/?)");
  std::smatch m;
  if (!std::regex_match(url, m, re))
    return invalid_argument("depth cache '" + url + "': expected redis://HOST[:PORT][/DB]");
  const int port = m[2].matched ? std::stoi(m[2].str()) : 6379;
  const int db = m[3].matched ? std::stoi(m[3].str()) : 0;
  if (port <= 0 || port > 65535) return invalid_argument("depth cache '" + url + "': bad port");
  return std::unique_ptr<RemoteStore>(
      std::make_unique<RedisStore>(m[1].str(), port, db, timeout, backoff, ttl));
}

}  // namespace i2p::service
