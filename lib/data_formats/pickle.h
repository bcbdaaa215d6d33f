// data_formats: a restricted reader for Python pickles of plain data — dicts, lists, tuples,
// strings, bytes, numbers and numpy arrays/scalars — as found in .npy files saved with
// allow_pickle (e.g. the RISE dataset's extrinsics). It interprets the pickle opcodes itself and
// never calls or imports anything: a pickle that names any other Python object (os.system, a
// class, ...) is refused with an error naming it. Bounded against hostile input: a length that
// runs past the end (however large) is refused, the values must be acyclic (a list that holds
// itself through the memo is refused), at most 64 levels deep and expand to at most 4M values.
#pragma once
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace dq::pickle {

struct Value;
using ValuePtr = std::shared_ptr<Value>;

struct NdArray {
  std::string dtype;             // numpy descr with byte order, e.g. "<f8"; "|O" for objects
  std::vector<int64_t> shape;
  std::vector<uint8_t> data;     // raw bytes (numeric dtypes), C order
  std::vector<ValuePtr> objects; // elements (object dtype)
  bool fortran = false;
};

struct Value {
  enum class Kind { kNone, kBool, kInt, kFloat, kStr, kBytes, kList, kTuple, kDict, kArray, kDtype, kGlobal, kMark };
  Kind kind = Kind::kNone;
  bool b = false;
  int64_t i = 0;
  double f = 0;
  std::string s;                                     // str, bytes, dtype descr, global "module.name"
  std::vector<ValuePtr> items;                       // list, tuple
  std::vector<std::pair<ValuePtr, ValuePtr>> dict;   // insertion order
  NdArray array;

  Value() = default;
  Value(const Value&) = default;
  Value& operator=(const Value&) = default;
  // Iterative: a value nested however deep is destroyed without recursing.
  ~Value();

  // Dict lookup by string key; nullptr if absent.
  ValuePtr get(const std::string& key) const;
  // Numeric contents (array of a numeric dtype, list/tuple of numbers, or a number) as doubles.
  std::vector<double> numbers(const std::string& where) const;
  std::vector<int64_t> array_shape() const;  // array shape, or {n} for a list of numbers
};

// Parses a pickle stream; `where` names the source in errors (dq::Error).
ValuePtr parse(const std::string& bytes, const std::string& where);

// Loads a .npy file that may hold a pickled object array (descr '|O'); returns the object
// (for a 0-d object array, its single element) or, for a numeric .npy, the array itself.
ValuePtr load_npy_any(const std::string& path);

}  // namespace dq::pickle
