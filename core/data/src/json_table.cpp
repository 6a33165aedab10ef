#include "json_table.hpp"

#include <cmath>
#include <cstdint>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>

namespace i2p::data::json_table {

namespace {

// SAX handler for `[ {flat record}, ... ]`. Depth 1: the array; 2: a record; 3 and 4: an array value (4 for
// one level of nesting, flattened). Anything deeper or of another shape stops the parse with a message.
class Handler : public nlohmann::json_sax<nlohmann::json> {
 public:
  Handler(std::string name, const std::function<Status(const Record&)>& on_record)
      : name_(std::move(name)), on_record_(on_record) {}

  bool null() override { return scalar(Value{}); }
  bool boolean(bool v) override {
    Value x;
    x.kind = Value::Kind::kBool;
    x.number = v ? 1 : 0;
    return scalar(std::move(x));
  }
  bool number_integer(number_integer_t v) override { return integer(static_cast<std::int64_t>(v)); }
  bool number_unsigned(number_unsigned_t v) override {
    if (v > static_cast<number_unsigned_t>(INT64_MAX)) return fail("an integer out of range");
    return integer(static_cast<std::int64_t>(v));
  }
  bool number_float(number_float_t v, const string_t&) override {
    if (depth_ >= 3) return number_in_array(v);
    Value x;
    x.kind = Value::Kind::kNumber;
    x.number = v;
    return scalar(std::move(x));
  }
  bool string(string_t& v) override {
    if (depth_ >= 3) return fail("a string inside an array field");
    Value x;
    x.kind = Value::Kind::kString;
    x.text = std::move(v);
    return scalar(std::move(x));
  }
  bool binary(binary_t&) override { return fail("binary data"); }
  bool start_object(std::size_t) override {
    if (depth_ != 1)
      return fail(depth_ == 0 ? "an object where the table's array was expected" : "a nested object");
    depth_ = 2;
    record_.clear();
    record_.where = name_ + ".json, record " + std::to_string(count_);
    return true;
  }
  bool key(string_t& k) override {
    key_ = std::move(k);
    return true;
  }
  bool end_object() override {
    depth_ = 1;
    ++count_;
    if (auto st = on_record_(record_); !st) {
      error_ = st.error();
      return false;
    }
    return true;
  }
  bool start_array(std::size_t) override {
    if (depth_ == 0) {
      depth_ = 1;
      return true;
    }
    if (depth_ == 1) return fail("an array where a record was expected");
    if (depth_ >= 4) return fail("arrays nested more than two deep");
    if (depth_ == 2) {
      array_ = Value{};
      array_.kind = Value::Kind::kNumbers;
    }
    ++depth_;
    return true;
  }
  bool end_array() override {
    if (depth_ == 1) {
      depth_ = 0;
      return true;
    }
    if (--depth_ == 2) record_.add(std::move(key_), std::move(array_));
    return true;
  }
  bool parse_error(std::size_t position, const std::string&, const nlohmann::detail::exception& e) override {
    error_ = invalid_argument(name_ + ".json: malformed JSON at byte " + std::to_string(position) + ": " +
                              e.what());
    return false;
  }

  const std::optional<Error>& error() const { return error_; }
  size_t count() const { return count_; }

 private:
  bool integer(std::int64_t v) {
    if (depth_ >= 3) return number_in_array(static_cast<double>(v));
    Value x;
    x.kind = Value::Kind::kNumber;
    x.number = static_cast<double>(v);
    x.integer = v;
    x.is_integer = true;
    return scalar(std::move(x));
  }
  bool number_in_array(double v) {
    if (array_.numbers.size() >= kMaxArrayValues) return fail("an array field longer than 64 values");
    array_.numbers.push_back(v);
    return true;
  }
  bool scalar(Value v) {
    if (depth_ != 2)
      return fail(depth_ < 2 ? "a value where a record was expected" : "a non-number inside an array field");
    record_.add(std::move(key_), std::move(v));
    return true;
  }
  bool fail(const std::string& what) {
    error_ = invalid_argument(name_ + ".json, record " + std::to_string(count_) + ": " + what);
    return false;
  }

  static constexpr size_t kMaxArrayValues = 64;  // the devkit's longest array field is camera_intrinsic (9)
  std::string name_;
  const std::function<Status(const Record&)>& on_record_;
  int depth_ = 0;
  size_t count_ = 0;
  std::string key_;
  Record record_;
  Value array_;
  std::optional<Error> error_;
};

Error field_error(const Record& r, const std::string& key, const std::string& what) {
  const Value* token = r.find("token");
  const std::string id =
      token && token->kind == Value::Kind::kString ? " (token " + token->text.substr(0, 40) + ")" : "";
  return invalid_argument(r.where + id + ": field '" + key + "' " + what);
}

}  // namespace

const Value* Record::find(const std::string& key) const {
  for (const auto& [k, v] : fields_)
    if (k == key) return &v;
  return nullptr;
}

Result<std::string> Record::string(const std::string& key) const {
  const Value* v = find(key);
  if (!v) return field_error(*this, key, "is missing");
  if (v->kind != Value::Kind::kString) return field_error(*this, key, "is not a string");
  return v->text;
}

Result<std::int64_t> Record::integer(const std::string& key) const {
  const Value* v = find(key);
  if (!v) return field_error(*this, key, "is missing");
  if (v->kind != Value::Kind::kNumber || !v->is_integer) return field_error(*this, key, "is not an integer");
  return v->integer;
}

Result<bool> Record::boolean(const std::string& key) const {
  const Value* v = find(key);
  if (!v) return field_error(*this, key, "is missing");
  if (v->kind != Value::Kind::kBool) return field_error(*this, key, "is not true or false");
  return v->number != 0;
}

Result<std::vector<double>> Record::numbers(const std::string& key, size_t expected) const {
  const Value* v = find(key);
  if (!v) return field_error(*this, key, "is missing");
  if (v->kind != Value::Kind::kNumbers) return field_error(*this, key, "is not an array of numbers");
  if (expected != 0 && v->numbers.size() != expected)
    return field_error(
        *this, key,
        "has " + std::to_string(v->numbers.size()) + " values, " + std::to_string(expected) + " expected");
  for (double x : v->numbers)
    if (!std::isfinite(x)) return field_error(*this, key, "holds a non-finite value");
  return v->numbers;
}

Status read(const std::filesystem::path& path, const std::string& name,
            const std::function<Status(const Record&)>& on_record) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return not_found("table '" + name + "' not found: " + path.string());
  Handler handler(name, on_record);
  const bool ok = nlohmann::json::sax_parse(in, &handler);
  if (handler.error()) return *handler.error();
  if (!ok) return invalid_argument(name + ".json: malformed JSON");
  return {};
}

}  // namespace i2p::data::json_table
