#include "data_formats/pickle.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <unordered_map>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "data_formats/npy.h"

namespace dq::pickle {
namespace {

using K = Value::Kind;
constexpr int kMaxDepth = 64;
constexpr int64_t kMaxNodes = 1 << 22;

ValuePtr make(K k) {
  auto v = std::make_shared<Value>();
  v->kind = k;
  return v;
}

bool is_global(const ValuePtr& v, std::initializer_list<const char*> names) {
  if (!v || v->kind != K::kGlobal) return false;
  for (const char* n : names)
    if (v->s == n) return true;
  return false;
}

// The only Python objects a data pickle may name. They are interpreted here, never imported.
const char* kAllowed[] = {
    "numpy.core.multiarray._reconstruct", "numpy._core.multiarray._reconstruct",
    "numpy.ndarray", "numpy.dtype",
    "numpy.core.multiarray.scalar", "numpy._core.multiarray.scalar",
    "numpy.core.numeric._frombuffer", "numpy._core.numeric._frombuffer",
    "_codecs.encode",
};

class Parser {
 public:
  Parser(const std::string& b, std::string where) : b_(b), where_(std::move(where)) {}

  // Whatever fails, the values made so far are unlinked one by one (teardown()): a hostile pickle's
  // deep nesting or cycle is never destroyed recursively.
  ValuePtr run() {
    try {
      ValuePtr v = parse_all();
      check_shape(v);
      return v;
    } catch (...) {
      teardown();
      throw;
    }
  }

 private:
  ValuePtr parse_all() {
    for (;;) {
      if (pos_ >= b_.size()) fail("pickle ends without STOP");
      uint8_t op = static_cast<uint8_t>(b_[pos_++]);
      switch (op) {
        case 0x80: take(1); break;   // PROTO
        case 0x95: take(8); break;   // FRAME
        case '(': push(make(K::kMark)); break;
        case '.': if (stack_.size() != 1) fail("malformed pickle (stack at STOP)"); return stack_.back();
        case ')': push(make(K::kTuple)); break;
        case ']': push(make(K::kList)); break;
        case '}': push(make(K::kDict)); break;
        case 0x85: tuple_of(1); break;
        case 0x86: tuple_of(2); break;
        case 0x87: tuple_of(3); break;
        case 't': { auto items = pop_mark(); auto t = make(K::kTuple); t->items = items; push(t); break; }
        case 'a': { auto v = pop(); auto l = top(); if (l->kind != K::kList) fail("APPEND to a non-list"); l->items.push_back(v); break; }
        case 'e': { auto items = pop_mark(); auto l = top(); if (l->kind != K::kList) fail("APPENDS to a non-list");
                    l->items.insert(l->items.end(), items.begin(), items.end()); break; }
        case 's': { auto v = pop(); auto k = pop(); auto d = top(); if (d->kind != K::kDict) fail("SETITEM on a non-dict");
                    d->dict.push_back({k, v}); break; }
        case 'u': { auto items = pop_mark(); auto d = top(); if (d->kind != K::kDict || items.size() % 2) fail("bad SETITEMS");
                    for (size_t i = 0; i < items.size(); i += 2) d->dict.push_back({items[i], items[i + 1]}); break; }
        case 'X': str(K::kStr, le(4)); break;
        case 0x8c: str(K::kStr, le(1)); break;
        case 0x8d: str(K::kStr, le(8)); break;
        case 'B': str(K::kBytes, le(4)); break;
        case 'C': str(K::kBytes, le(1)); break;
        case 0x8e: str(K::kBytes, le(8)); break;
        case 0x96: str(K::kBytes, le(8)); break;  // BYTEARRAY8 (protocol 5, in-band buffer)
        case 0x98: break;                          // READONLY_BUFFER: no-op for plain bytes
        case 0x97: fail("pickle uses out-of-band buffers (NEXT_BUFFER); not supported");
        case 'J': { auto v = make(K::kInt); v->i = static_cast<int32_t>(le(4)); push(v); break; }
        case 'K': { auto v = make(K::kInt); v->i = static_cast<int64_t>(le(1)); push(v); break; }
        case 'M': { auto v = make(K::kInt); v->i = static_cast<int64_t>(le(2)); push(v); break; }
        case 0x8a: long1(); break;
        case 'G': { uint64_t u = 0; for (int k = 0; k < 8; ++k) u = (u << 8) | static_cast<uint8_t>(take(1)[0]);
                    auto v = make(K::kFloat); std::memcpy(&v->f, &u, 8); push(v); break; }
        case 0x88: { auto v = make(K::kBool); v->b = true; push(v); break; }
        case 0x89: { auto v = make(K::kBool); v->b = false; push(v); break; }
        case 'N': push(make(K::kNone)); break;
        case 'q': memo_[le(1)] = top(); break;
        case 'r': memo_[le(4)] = top(); break;
        case 0x94: memo_[memo_.size()] = top(); break;
        case 'h': get(le(1)); break;
        case 'j': get(le(4)); break;
        case 'c': { std::string mod = line(), name = line(); global(mod + "." + name); break; }
        case 0x93: { auto name = pop(), mod = pop();
                     if (mod->kind != K::kStr || name->kind != K::kStr) fail("bad STACK_GLOBAL");
                     global(mod->s + "." + name->s); break; }
        case 'R': { auto args = pop(); auto fn = pop(); push(reduce(fn, args)); break; }
        case 'b': { auto state = pop(); build(top(), state); break; }
        default:
          fail(fmt::format("unsupported pickle opcode 0x{:02x} at byte {} (only plain data is read)", op, pos_ - 1));
      }
    }
  }

  // The values a value refers to (container items, dict keys and values, object-array elements).
  template <class F>
  static void for_children(const Value& v, F&& f) {
    for (const auto& c : v.items) f(c);
    for (const auto& [k, x] : v.dict) f(k), f(x);
    for (const auto& c : v.array.objects) f(c);
  }
  // Every value made (the result, and whatever the memo and the stack still hold) must be acyclic
  // (no value containing itself through the memo), at most kMaxDepth levels deep, and expand to at
  // most kMaxNodes values (shared sub-values counted each time they appear: 60 lists each holding
  // the next twice expand to 2^60). One iterative pass over the distinct values (longest path and
  // expanded size by dynamic programming), so neither this check, nor reading the result, nor
  // destroying it recurses deeper than kMaxDepth.
  void check_shape(const ValuePtr& result) {
    struct Info {
      int state = 0;  // 1 in progress, 2 done
      int depth = 1;
      int64_t count = 1;
    };
    std::unordered_map<const Value*, Info> info;
    struct Frame {
      const Value* v;
      std::vector<const Value*> kids;
      size_t next = 0;
    };
    std::vector<const Value*> roots = {result.get()};
    for (const auto& v : stack_) roots.push_back(v.get());
    for (const auto& [k, v] : memo_) roots.push_back(v.get());
    std::vector<Frame> path;
    auto open = [&](const Value* v) {
      Frame f{v, {}, 0};
      for_children(*v, [&](const ValuePtr& x) {
        if (!x) fail("malformed pickle (a missing value)");
        f.kids.push_back(x.get());
      });
      info[v].state = 1;
      path.push_back(std::move(f));
    };
    for (const Value* r : roots) {
      if (!r || info[r].state == 2) continue;
      open(r);
      while (!path.empty()) {
        Frame& f = path.back();
        if (f.next < f.kids.size()) {
          const Value* c = f.kids[f.next++];
          const int st = info[c].state;
          if (st == 1) fail("the pickle holds a value that contains itself (a memo cycle); refusing it");
          if (st == 0) open(c);
          continue;
        }
        Info& me = info[f.v];
        for (const Value* c : f.kids) {
          const Info& ci = info[c];
          me.depth = std::max(me.depth, ci.depth + 1);
          me.count = std::min<int64_t>(kMaxNodes + 1, me.count + ci.count);
        }
        me.state = 2;
        if (me.depth > kMaxDepth) fail(fmt::format("the pickle nests deeper than {} levels; refusing it", kMaxDepth));
        if (me.count > kMaxNodes) fail(fmt::format("the pickle expands to more than {} values; refusing it", kMaxNodes));
        path.pop_back();
      }
    }
  }
  // Unlinks every value reachable from the stack and the memo, one at a time.
  void teardown() {
    std::vector<ValuePtr> todo(stack_.begin(), stack_.end());
    for (auto& [k, v] : memo_) todo.push_back(v);
    stack_.clear();
    memo_.clear();
    while (!todo.empty()) {
      ValuePtr v = std::move(todo.back());
      todo.pop_back();
      if (!v) continue;
      for (auto& c : v->items) todo.push_back(std::move(c));
      for (auto& [k, x] : v->dict) todo.push_back(std::move(k)), todo.push_back(std::move(x));
      for (auto& c : v->array.objects) todo.push_back(std::move(c));
      v->items.clear();
      v->dict.clear();
      v->array.objects.clear();
    }
  }

  [[noreturn]] void fail(const std::string& what) { throw Error(where_, what); }
  std::string take(size_t n) {
    if (n > b_.size() - pos_) fail(fmt::format("truncated pickle (a length of {} at byte {}, {} bytes left)", n, pos_, b_.size() - pos_));
    std::string s = b_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  uint64_t le(int n) {
    std::string s = take(n);
    uint64_t v = 0;
    for (int k = n - 1; k >= 0; --k) v = (v << 8) | static_cast<uint8_t>(s[k]);
    return v;
  }
  std::string line() {
    auto e = b_.find('\n', pos_);
    if (e == std::string::npos) fail("truncated pickle");
    std::string s = b_.substr(pos_, e - pos_);
    pos_ = e + 1;
    return s;
  }
  void push(ValuePtr v) { stack_.push_back(std::move(v)); }
  ValuePtr pop() {
    if (stack_.empty() || stack_.back()->kind == K::kMark) fail("malformed pickle (stack underflow)");
    auto v = stack_.back();
    stack_.pop_back();
    return v;
  }
  ValuePtr top() {
    if (stack_.empty()) fail("malformed pickle (empty stack)");
    return stack_.back();
  }
  std::vector<ValuePtr> pop_mark() {
    std::vector<ValuePtr> items;
    while (!stack_.empty() && stack_.back()->kind != K::kMark) {
      items.push_back(stack_.back());
      stack_.pop_back();
    }
    if (stack_.empty()) fail("malformed pickle (no MARK)");
    stack_.pop_back();
    return {items.rbegin(), items.rend()};
  }
  void tuple_of(int n) {
    auto t = make(K::kTuple);
    for (int k = 0; k < n; ++k) t->items.insert(t->items.begin(), pop());
    push(t);
  }
  void str(K kind, uint64_t n) {
    auto v = make(kind);
    v->s = take(n);
    push(v);
  }
  void long1() {
    uint64_t n = le(1);
    if (n > 8) fail("integer too large");
    std::string s = take(n);
    int64_t v = 0;
    for (int k = static_cast<int>(n) - 1; k >= 0; --k) v = (v << 8) | static_cast<uint8_t>(s[k]);
    if (n > 0 && n < 8 && (static_cast<uint8_t>(s[n - 1]) & 0x80)) v -= int64_t{1} << (8 * n);
    auto r = make(K::kInt);
    r->i = v;
    push(r);
  }
  void get(uint64_t k) {
    auto it = memo_.find(k);
    if (it == memo_.end()) fail("pickle refers to an unknown memo entry");
    push(it->second);
  }
  void global(const std::string& name) {
    for (const char* a : kAllowed)
      if (name == a) {
        auto g = make(K::kGlobal);
        g->s = name;
        push(g);
        return;
      }
    fail("pickle references the Python object '" + name +
         "'; refusing it (only numpy arrays, dicts, lists, strings and numbers are read, nothing is executed)");
  }
  ValuePtr reduce(const ValuePtr& fn, const ValuePtr& args) {
    if (args->kind != K::kTuple) fail("REDUCE without an argument tuple");
    const auto& a = args->items;
    if (is_global(fn, {"numpy.core.multiarray._reconstruct", "numpy._core.multiarray._reconstruct"})) {
      if (a.empty() || !is_global(a[0], {"numpy.ndarray"})) fail("numpy _reconstruct of something other than ndarray");
      return make(K::kArray);
    }
    if (is_global(fn, {"numpy.dtype"})) {
      if (a.empty() || a[0]->kind != K::kStr) fail("numpy.dtype without a type string");
      auto d = make(K::kDtype);
      d->s = a[0]->s;  // e.g. "f8", "O8", "i4"
      return d;
    }
    if (is_global(fn, {"_codecs.encode"})) {
      if (a.size() != 2 || a[0]->kind != K::kStr) fail("bad _codecs.encode");
      // latin1: each code point below 256 is one byte; the str holds UTF-8.
      auto out = make(K::kBytes);
      const std::string& u = a[0]->s;
      for (size_t k = 0; k < u.size(); ++k) {
        auto c = static_cast<uint8_t>(u[k]);
        if (c < 0x80) out->s += static_cast<char>(c);
        else if ((c & 0xE0) == 0xC0 && k + 1 < u.size()) {
          out->s += static_cast<char>(((c & 0x1F) << 6) | (static_cast<uint8_t>(u[k + 1]) & 0x3F));
          ++k;
        } else fail("bad latin1 string in pickle");
      }
      return out;
    }
    if (is_global(fn, {"numpy.core.numeric._frombuffer", "numpy._core.numeric._frombuffer"})) {
      // Protocol 5: _frombuffer(buffer, dtype, shape, order)
      if (a.size() != 4 || a[0]->kind != K::kBytes || a[1]->kind != K::kDtype || a[2]->kind != K::kTuple ||
          a[3]->kind != K::kStr)
        fail("bad numpy _frombuffer arguments");
      auto arr = make(K::kArray);
      arr->array.dtype = dtype_descr(*a[1]);
      for (const auto& d : a[2]->items) {
        if (d->kind != K::kInt) fail("bad numpy array shape");
        arr->array.shape.push_back(d->i);
      }
      arr->array.fortran = a[3]->s == "F";
      arr->array.data.assign(a[0]->s.begin(), a[0]->s.end());
      return arr;
    }
    if (is_global(fn, {"numpy.core.multiarray.scalar", "numpy._core.multiarray.scalar"})) {
      if (a.size() != 2 || a[0]->kind != K::kDtype || a[1]->kind != K::kBytes) fail("bad numpy scalar");
      auto arr = make(K::kArray);
      arr->array.dtype = dtype_descr(*a[0]);
      arr->array.data.assign(a[1]->s.begin(), a[1]->s.end());
      return arr;  // 0-d array
    }
    fail("REDUCE of a value that is not an allowed callable");
  }
  static std::string dtype_descr(const Value& d) {
    std::string t = d.s;  // "f8" / "O8" / "i4" / "b1" / "u1"
    std::string order = d.array.dtype.empty() ? "<" : d.array.dtype;  // set by BUILD
    if (t[0] == 'O') return "|O";
    if (t.size() >= 2 && t.substr(1) == "1") order = "|";
    if (order == "=") order = "<";
    return order + t;
  }
  void build(const ValuePtr& obj, const ValuePtr& state) {
    if (obj->kind == K::kDtype) {
      if (state->kind == K::kTuple && state->items.size() > 1 && state->items[1]->kind == K::kStr)
        obj->array.dtype = state->items[1]->s;  // byte order
      if (obj->array.dtype == ">") fail("big-endian arrays are not supported");
      return;
    }
    if (obj->kind != K::kArray) fail("BUILD on a value that is not a numpy array or dtype");
    if (state->kind != K::kTuple || state->items.size() != 5) fail("unexpected numpy array state");
    const auto& s = state->items;
    auto& arr = obj->array;
    arr.shape.clear();
    if (s[1]->kind != K::kTuple) fail("bad numpy array shape");
    for (const auto& d : s[1]->items) {
      if (d->kind != K::kInt) fail("bad numpy array shape");
      arr.shape.push_back(d->i);
    }
    if (s[2]->kind != K::kDtype) fail("bad numpy array dtype");
    arr.dtype = dtype_descr(*s[2]);
    arr.fortran = s[3]->kind == K::kBool && s[3]->b;
    if (arr.dtype == "|O") {
      if (s[4]->kind != K::kList) fail("object array without element list");
      arr.objects = s[4]->items;
    } else {
      if (s[4]->kind != K::kBytes) fail("numeric array without raw bytes");
      arr.data.assign(s[4]->s.begin(), s[4]->s.end());
    }
  }

  const std::string& b_;
  std::string where_;
  size_t pos_ = 0;
  std::vector<ValuePtr> stack_;
  std::map<uint64_t, ValuePtr> memo_;
};

}  // namespace

Value::~Value() {
  std::vector<ValuePtr> todo;
  auto unlink = [&todo](Value& v) {
    for (auto& c : v.items) todo.push_back(std::move(c));
    for (auto& [k, x] : v.dict) todo.push_back(std::move(k)), todo.push_back(std::move(x));
    for (auto& c : v.array.objects) todo.push_back(std::move(c));
    v.items.clear();
    v.dict.clear();
    v.array.objects.clear();
  };
  unlink(*this);
  while (!todo.empty()) {
    ValuePtr p = std::move(todo.back());
    todo.pop_back();
    if (p && p.use_count() == 1) unlink(*p);  // the last owner: its children first, so it dies childless
  }
}

ValuePtr Value::get(const std::string& key) const {
  for (const auto& [k, v] : dict)
    if (k->kind == K::kStr && k->s == key) return v;
  return nullptr;
}

std::vector<int64_t> Value::array_shape() const {
  if (kind == K::kArray) return array.shape;
  if (kind == K::kList || kind == K::kTuple) return {static_cast<int64_t>(items.size())};
  return {};
}

std::vector<double> Value::numbers(const std::string& where) const {
  switch (kind) {
    case K::kInt: return {static_cast<double>(i)};
    case K::kFloat: return {f};
    case K::kBool: return {b ? 1.0 : 0.0};
    case K::kList:
    case K::kTuple: {
      std::vector<double> out;
      for (const auto& it : items) {
        auto v = it->numbers(where);
        out.insert(out.end(), v.begin(), v.end());
      }
      return out;
    }
    case K::kArray: {
      if (array.dtype == "|O") {
        std::vector<double> out;
        for (const auto& it : array.objects) {
          auto v = it->numbers(where);
          out.insert(out.end(), v.begin(), v.end());
        }
        return out;
      }
      if (array.fortran) throw Error(where, "Fortran-ordered arrays are not supported");
      npy::Array a;
      a.dtype = array.dtype;
      a.shape = array.shape;
      a.data = array.data;
      int64_t n = a.size();
      if (a.item_size() == 0 || static_cast<size_t>(n) * a.item_size() != a.data.size())
        throw Error(where, "numpy array data does not match its shape/dtype " + a.dtype);
      return npy::to_doubles(a, where);
    }
    default: throw Error(where, "expected numbers");
  }
}

ValuePtr parse(const std::string& bytes, const std::string& where) { return Parser(bytes, where).run(); }

ValuePtr load_npy_any(const std::string& path) {
  std::string b = fs::read_file(path);
  if (b.size() < 10 || std::memcmp(b.data(), "\x93NUMPY", 6) != 0) throw Error(path, "not a .npy file (bad magic)");
  int major = static_cast<uint8_t>(b[6]);
  if (major < 1 || major > 3) throw Error(path, fmt::format("unsupported .npy format version {}", major));
  // Versions 2 and 3 have a 4-byte header length: bytes 8..11 (a 10-byte file was read past its end).
  if (major != 1 && b.size() < 12) throw Error(path, "truncated .npy header");
  size_t hlen = major == 1 ? (static_cast<uint8_t>(b[8]) | (static_cast<uint8_t>(b[9]) << 8))
                           : (static_cast<uint8_t>(b[8]) | (static_cast<uint8_t>(b[9]) << 8) |
                              (static_cast<uint8_t>(b[10]) << 16) | (static_cast<size_t>(static_cast<uint8_t>(b[11])) << 24));
  size_t hstart = major == 1 ? 10 : 12;
  if (hstart + hlen > b.size()) throw Error(path, "truncated .npy header");
  std::string header = b.substr(hstart, hlen);
  if (header.find("'descr': '|O'") == std::string::npos) {
    npy::Array a = npy::parse(b, path);
    auto v = make(K::kArray);
    v->array.dtype = a.dtype;
    v->array.shape = a.shape;
    v->array.data = a.data;
    return v;
  }
  ValuePtr obj = parse(b.substr(hstart + hlen), path);
  if (obj->kind != K::kArray || obj->array.dtype != "|O") throw Error(path, "object .npy does not hold an object array");
  if (obj->array.shape.empty() && obj->array.objects.size() == 1) return obj->array.objects[0];
  return obj;
}

}  // namespace dq::pickle
