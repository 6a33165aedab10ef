// Streaming reader of the nuScenes devkit's tables: a JSON file holding one array of flat records, e.g.
//   [{"token": "ab12...", "timestamp": 1532402927647951, "translation": [1.0, 2.0, 0.0], ...}, ...]
// Each record is handed to a callback as it is read (nlohmann's SAX interface), so a 1 GB table of
// v1.0-trainval costs only the records the caller keeps. Values: strings, numbers, booleans, null, and arrays
// of numbers (nested arrays such as camera_intrinsic's 3x3 are flattened row by row). Deeper nesting, objects
// inside records and arrays of strings are rejected with the table's name.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "i2p/common/result.hpp"

namespace i2p::data::json_table {

struct Value {
  enum class Kind { kNull, kString, kNumber, kBool, kNumbers };
  Kind kind = Kind::kNull;
  std::string text;          // kString
  double number = 0;         // kNumber (also kBool: 0 or 1)
  std::int64_t integer = 0;  // kNumber given as an integer (exact, e.g. timestamps in microseconds)
  bool is_integer = false;
  std::vector<double> numbers;  // kNumbers, flattened
};

class Record {
 public:
  void clear() { fields_.clear(); }
  void add(std::string key, Value value) { fields_.emplace_back(std::move(key), std::move(value)); }
  const Value* find(const std::string& key) const;
  // Typed access; the error names the table, the field and (when known) the record's token.
  Result<std::string> string(const std::string& key) const;
  Result<std::int64_t> integer(const std::string& key) const;
  Result<bool> boolean(const std::string& key) const;
  Result<std::vector<double>> numbers(const std::string& key,
                                      size_t expected) const;  // expected 0 = any count
  std::string where;  // "sample_data.json, record 12" (set by the reader)

 private:
  std::vector<std::pair<std::string, Value>> fields_;
};

// Reads ROOT/<version>/<name>.json, calling on_record for every record in file order; a callback error stops
// the read and is returned. NOT_FOUND names the missing table; INVALID_ARGUMENT a malformed one.
Status read(const std::filesystem::path& path, const std::string& name,
            const std::function<Status(const Record&)>& on_record);

}  // namespace i2p::data::json_table
