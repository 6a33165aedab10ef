// Client-supplied text in messages: never echoed whole. excerpt() quotes at most max_chars bytes of it,
// replaces bytes that are not printable ASCII by '?', and states the full length when it cut.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace i2p {

// The most characters of a client's string that an error message or log line repeats.
inline constexpr std::size_t kMaxEchoChars = 200;

// 'abc' for short text; 'abc...' (9000 characters) when longer than max_chars.
inline std::string excerpt(std::string_view text, std::size_t max_chars = kMaxEchoChars) {
  const std::size_t n = text.size() < max_chars ? text.size() : max_chars;
  std::string out = "'";
  out.reserve(n + 40);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
  }
  out.push_back('\'');
  if (n < text.size()) out += "... (" + std::to_string(text.size()) + " characters)";
  return out;
}

}  // namespace i2p
