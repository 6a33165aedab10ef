#include "i2p/service/auth.hpp"

#include <openssl/crypto.h>
#include <openssl/evp.h>

#include <cctype>
#include <set>
#include <sstream>

#include "i2p/common/file.hpp"

namespace i2p::service {

namespace {

constexpr size_t kMaxNameChars = 64;
constexpr size_t kMinTokenChars = 16;
constexpr size_t kMaxTokenChars = 512;

std::array<unsigned char, 32> sha256(std::string_view text) {
  std::array<unsigned char, 32> out{};
  unsigned int n = 0;
  EVP_Digest(text.data(), text.size(), out.data(), &n, EVP_sha256(), nullptr);
  return out;
}

bool valid_name(const std::string& n) {
  if (n.empty() || n.size() > kMaxNameChars) return false;
  for (char c : n)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) return false;
  return n != kAnonymousCaller && n != kUnauthenticatedCaller;
}

bool valid_token(const std::string& t) {
  if (t.size() < kMinTokenChars || t.size() > kMaxTokenChars) return false;
  for (char c : t)
    if (c <= 0x20 || c >= 0x7f) return false;
  return true;
}

}  // namespace

Result<TokenTable> TokenTable::parse(const std::string& text, const std::string& what) {
  TokenTable t;
  std::set<std::string> names;
  std::set<std::array<unsigned char, 32>> digests;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream fields(line);
    std::string name, token, extra;
    if (!(fields >> name)) continue;  // blank or comment
    const std::string where = what + ":" + std::to_string(number);
    if (!(fields >> token) || (fields >> extra))
      return invalid_argument(where + ": expected `NAME TOKEN` (two fields)");
    if (!valid_name(name))
      return invalid_argument(where + ": a name is 1-64 letters, digits, '.', '_' or '-' (and not '" +
                              kAnonymousCaller + "' or '" + kUnauthenticatedCaller + "')");
    if (!valid_token(token))
      return invalid_argument(where + ": a token is 16-512 printable characters without spaces");
    if (!names.insert(name).second) return invalid_argument(where + ": the name " + name + " appears twice");
    auto digest = sha256(token);
    if (!digests.insert(digest).second)
      return invalid_argument(where + ": this token is already another name's");
    t.entries_.push_back({name, digest});
  }
  if (t.entries_.empty())
    return invalid_argument(what + ": no `NAME TOKEN` line (every call would be refused)");
  return t;
}

Result<TokenTable> TokenTable::load(const std::filesystem::path& path) {
  auto text = read_file(path, "--auth-tokens");
  if (!text) return text.error();
  return parse(*text, path.string());
}

std::optional<std::string> TokenTable::lookup(std::string_view token) const {
  if (token.size() > kMaxTokenChars) return std::nullopt;  // no table token is longer: nothing to compare
  const auto digest = sha256(token);
  const Entry* found = nullptr;
  for (const auto& e : entries_)
    if (CRYPTO_memcmp(e.digest.data(), digest.data(), digest.size()) == 0) found = &e;
  if (!found) return std::nullopt;
  return found->name;
}

std::vector<std::string> TokenTable::names() const {
  std::vector<std::string> out;
  for (const auto& e : entries_) out.push_back(e.name);
  return out;
}

std::optional<std::string_view> bearer_token(std::string_view a) {
  constexpr std::string_view scheme = "bearer ";
  if (a.size() <= scheme.size()) return std::nullopt;
  for (size_t i = 0; i < scheme.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(a[i])) != scheme[i]) return std::nullopt;
  a.remove_prefix(scheme.size());
  while (!a.empty() && a.front() == ' ') a.remove_prefix(1);
  if (a.empty()) return std::nullopt;
  return a;
}

Status Authenticator::reload() {
  auto t = TokenTable::load(path_);
  if (!t) return t.error();
  std::lock_guard lock(mutex_);
  table_ = std::make_shared<const TokenTable>(std::move(*t));
  return {};
}

std::shared_ptr<const TokenTable> Authenticator::table() const {
  std::lock_guard lock(mutex_);
  return table_;
}

}  // namespace i2p::service
