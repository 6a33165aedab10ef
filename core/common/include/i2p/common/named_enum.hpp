// Enumerations that have names on the command line, in tables and files: one table per enumeration, read
// both ways. Unknown text is refused naming what was expected (and quoted with excerpt()).
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <string_view>

#include "i2p/common/result.hpp"
#include "i2p/common/text.hpp"

namespace i2p {

template <class E>
struct EnumName {
  E value;
  const char* name;
};

// The name of `value`: its first entry in `table` ("" when it has none).
template <class E, std::size_t N>
const char* enum_name(E value, const std::array<EnumName<E>, N>& table) {
  for (const auto& e : table)
    if (e.value == value) return e.name;
  return "";
}

// "a, b or c": the table's names in order (a value listed twice, an alias, appears under each name).
template <class E, std::size_t N>
std::string enum_names(const std::array<EnumName<E>, N>& table) {
  std::string out;
  for (std::size_t i = 0; i < N; ++i) {
    if (i > 0) out += i + 1 == N ? " or " : ", ";
    out += table[i].name;
  }
  return out;
}

// The value named `text` in `table`; else INVALID_ARGUMENT "<what> 'text' is unknown (expected a, b or c)".
template <class E, std::size_t N>
Result<E> parse_enum(std::string_view text, const std::array<EnumName<E>, N>& table,
                     const std::string& what) {
  for (const auto& e : table)
    if (text == e.name) return e.value;
  return invalid_argument(what + " " + excerpt(text, 32) + " is unknown (expected " + enum_names(table) +
                          ")");
}

}  // namespace i2p
