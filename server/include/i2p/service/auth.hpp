// Bearer tokens of the service: a file of `NAME TOKEN` lines ('#' starts a comment), read at start and on
// SIGHUP. A caller presents `authorization: Bearer TOKEN` metadata; the token is compared against every
// known one in constant time (SHA-256 digests compared with CRYPTO_memcmp), and the caller's NAME, never the
// token, is what logs and metrics see. Names are the only label values a caller can cause, so the metrics'
// cardinality is bounded by the file.
#pragma once

#include <array>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "i2p/common/result.hpp"

namespace i2p::service {

// The caller label of calls on a server without tokens, and of calls refused for their token.
inline constexpr const char* kAnonymousCaller = "anonymous";
inline constexpr const char* kUnauthenticatedCaller = "unauthenticated";

class TokenTable {
 public:
  // Parses the file's text: one `NAME TOKEN` per line, names of letters, digits and . _ - (at most 64),
  // tokens of at least 16 printable characters without spaces (at most 512); names and tokens unique.
  static Result<TokenTable> parse(const std::string& text, const std::string& what);
  static Result<TokenTable> load(const std::filesystem::path& path);

  // The caller's name for a presented token, or nothing. Every entry is compared whatever matches.
  std::optional<std::string> lookup(std::string_view token) const;
  size_t size() const { return entries_.size(); }
  std::vector<std::string> names() const;

 private:
  struct Entry {
    std::string name;
    std::array<unsigned char, 32> digest;
  };
  std::vector<Entry> entries_;
};

// The token of `authorization: Bearer TOKEN` metadata (scheme case-insensitive), or nothing.
std::optional<std::string_view> bearer_token(std::string_view authorization);

// A reloadable table shared by the handlers: readers take a snapshot, reload() swaps it whole (a failed
// reload keeps the old table).
class Authenticator {
 public:
  explicit Authenticator(std::filesystem::path path) : path_(std::move(path)) {}
  Status reload();
  std::shared_ptr<const TokenTable> table() const;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  mutable std::mutex mutex_;
  std::shared_ptr<const TokenTable> table_;
};

}  // namespace i2p::service
