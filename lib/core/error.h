// dq/core: errors. Library code throws on bad input with the offending file and values
// in the message; only the CLI edge catches, maps to an exit code and prints one line.
#pragma once
#include <stdexcept>
#include <string>

namespace dq {

// A problem with data or the environment at run time (exit code 1).
// `where` is the file (optionally with ":offset") the problem is in; may be empty.
class Error : public std::runtime_error {
 public:
  Error(std::string where, const std::string& what)
      : std::runtime_error(what), where_(std::move(where)) {}
  explicit Error(const std::string& what) : std::runtime_error(what) {}
  const std::string& where() const { return where_; }
  // "<where>: <what>" or just "<what>".
  std::string message() const;

 private:
  std::string where_;
};

// The command line was wrong (exit code 2).
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Broken internal invariant: a bug in dq, never bad input.
[[noreturn]] void invariant_failed(const char* expr, const char* file, int line);

}  // namespace dq

#define DQ_CHECK(cond) \
  ((cond) ? (void)0 : ::dq::invariant_failed(#cond, __FILE__, __LINE__))
