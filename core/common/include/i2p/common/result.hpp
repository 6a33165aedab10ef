// Expected failures as values: Result<T> holds either a T or an Error (code + message naming the field
// and the problem). The service maps ErrorCode to gRPC status codes in one function.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace i2p {

enum class ErrorCode {
  kInvalidArgument,  // the input is malformed (wrong size, dtype, non-finite values, ...)
  kNotFound,         // a named thing (file, frame, key, engine) does not exist
  kIoError,          // a file exists but could not be read
  kUnimplemented,    // the operation is not available in this build or engine
  kInternal,         // a broken invariant inside the library
  // The service's refusals (the core never returns these):
  kUnavailable,        // not now: queue full, draining, or the deadline shorter than the queue's wait
  kResourceExhausted,  // a per-caller bound is reached
  kDeadlineExceeded,   // the request's deadline passed before it was computed
  kCancelled,          // the client cancelled the call
  kUnauthenticated,    // no valid credentials
};

const char* to_string(ErrorCode code);

struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;
};

inline Error invalid_argument(std::string message) {
  return {ErrorCode::kInvalidArgument, std::move(message)};
}
inline Error not_found(std::string message) { return {ErrorCode::kNotFound, std::move(message)}; }
inline Error io_error(std::string message) { return {ErrorCode::kIoError, std::move(message)}; }

// Thrown only by Result::value() on an error, i.e. when the caller broke the "check ok() first" contract
// or chose to turn an error into an exception at a program's edge.
class ResultError : public std::runtime_error {
 public:
  explicit ResultError(const Error& error)
      : std::runtime_error(std::string(to_string(error.code)) + ": " + error.message), error_(error) {}
  const Error& error() const { return error_; }

 private:
  Error error_;
};

template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : state_(std::move(value)) {}      // NOLINT(google-explicit-constructor)
  Result(Error error) : state_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool ok() const { return std::holds_alternative<T>(state_); }
  explicit operator bool() const { return ok(); }

  const T& value() const& {
    check();
    return std::get<T>(state_);
  }
  T& value() & {
    check();
    return std::get<T>(state_);
  }
  T&& value() && {
    check();
    return std::get<T>(std::move(state_));
  }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

  // Precondition: !ok().
  const Error& error() const { return std::get<Error>(state_); }

 private:
  void check() const {
    if (!ok()) throw ResultError(std::get<Error>(state_));
  }
  std::variant<T, Error> state_;
};

// Result<void> equivalent.
class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(Error error) : error_(std::move(error)), ok_(false) {}  // NOLINT(google-explicit-constructor)
  bool ok() const { return ok_; }
  explicit operator bool() const { return ok_; }
  const Error& error() const { return error_; }

 private:
  Error error_;
  bool ok_ = true;
};

inline const char* to_string(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
      return "INVALID_ARGUMENT";
    case ErrorCode::kNotFound:
      return "NOT_FOUND";
    case ErrorCode::kIoError:
      return "IO_ERROR";
    case ErrorCode::kUnimplemented:
      return "UNIMPLEMENTED";
    case ErrorCode::kInternal:
      return "INTERNAL";
    case ErrorCode::kUnavailable:
      return "UNAVAILABLE";
    case ErrorCode::kResourceExhausted:
      return "RESOURCE_EXHAUSTED";
    case ErrorCode::kDeadlineExceeded:
      return "DEADLINE_EXCEEDED";
    case ErrorCode::kCancelled:
      return "CANCELLED";
    case ErrorCode::kUnauthenticated:
      return "UNAUTHENTICATED";
  }
  return "UNKNOWN";
}

}  // namespace i2p
