#include "exports/parquet.h"

#include <cstring>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"

namespace dq::exports {

namespace {

// ---- Thrift compact protocol (the subset the footer needs) -----------------------------------
struct Thrift {
  std::string out;
  std::vector<int> last{0};  // last field id per open struct
  void varint(uint64_t v) {
    while (v >= 0x80) out += static_cast<char>((v & 0x7f) | 0x80), v >>= 7;
    out += static_cast<char>(v);
  }
  static uint64_t zigzag(int64_t v) { return (static_cast<uint64_t>(v) << 1) ^ static_cast<uint64_t>(v >> 63); }
  void field(int id, int type) {
    const int delta = id - last.back();
    if (delta > 0 && delta <= 15) out += static_cast<char>(delta << 4 | type);
    else out += static_cast<char>(type), varint(zigzag(id));
    last.back() = id;
  }
  void i32(int id, int64_t v) { field(id, 5), varint(zigzag(v)); }
  void i64(int id, int64_t v) { field(id, 6), varint(zigzag(v)); }
  void str(int id, const std::string& s) { field(id, 8), varint(s.size()), out += s; }
  void begin(int id) { field(id, 12), last.push_back(0); }  // a struct field
  void begin_elem() { last.push_back(0); }                  // a struct list element
  void end() { out += '\0', last.pop_back(); }
  void list(int id, int elem_type, size_t n) {
    field(id, 9);
    if (n < 15) out += static_cast<char>(n << 4 | elem_type);
    else out += static_cast<char>(0xf0 | elem_type), varint(n);
  }
  void elem_i32(int64_t v) { varint(zigzag(v)); }
  void elem_str(const std::string& s) { varint(s.size()), out += s; }
};

// RLE / bit-packed hybrid runs of 1-bit levels, with the 4-byte length prefix of data page v1.
std::string levels(const std::vector<std::pair<uint64_t, uint8_t>>& runs) {
  std::string body;
  for (const auto& [count, value] : runs) {
    uint64_t h = count << 1;  // RLE run header
    while (h >= 0x80) body += static_cast<char>((h & 0x7f) | 0x80), h >>= 7;
    body += static_cast<char>(h);
    body += static_cast<char>(value);  // bit width 1: one byte
  }
  std::string s(4, '\0');
  const uint32_t n = static_cast<uint32_t>(body.size());
  std::memcpy(s.data(), &n, 4);
  return s + body;
}

template <class T>
std::string plain(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

}  // namespace

void ParquetWriter::add_int64(const std::string& name, std::vector<int64_t> v) {
  cols_.push_back({name, 2, 0, false, static_cast<int64_t>(v.size()), plain(v)});
}
void ParquetWriter::add_float(const std::string& name, std::vector<float> v) {
  cols_.push_back({name, 4, 0, false, static_cast<int64_t>(v.size()), plain(v)});
}
void ParquetWriter::add_double(const std::string& name, std::vector<double> v) {
  cols_.push_back({name, 5, 0, false, static_cast<int64_t>(v.size()), plain(v)});
}
void ParquetWriter::add_string(const std::string& name, std::vector<std::string> v) {
  std::string b;
  for (const auto& s : v) {
    const uint32_t n = static_cast<uint32_t>(s.size());
    b.append(reinterpret_cast<const char*>(&n), 4);
    b += s;
  }
  cols_.push_back({name, 6, 0, true, static_cast<int64_t>(v.size()), b});
}
void ParquetWriter::add_float_list(const std::string& name, std::vector<float> v, int width) {
  if (width <= 0 || v.size() % static_cast<size_t>(width)) throw Error(name, "list column: values not a multiple of its width");
  cols_.push_back({name, 4, width, false, static_cast<int64_t>(v.size() / static_cast<size_t>(width)), plain(v)});
}
void ParquetWriter::add_double_list(const std::string& name, std::vector<double> v, int width) {
  if (width <= 0 || v.size() % static_cast<size_t>(width)) throw Error(name, "list column: values not a multiple of its width");
  cols_.push_back({name, 5, width, false, static_cast<int64_t>(v.size() / static_cast<size_t>(width)), plain(v)});
}

void ParquetWriter::write(const std::filesystem::path& path) const {
  if (cols_.empty()) throw Error(path.string(), "a parquet file needs a column");
  const int64_t rows = cols_[0].rows;
  for (const auto& c : cols_)
    if (c.rows != rows) throw Error(path.string(), fmt::format("column {} has {} rows, {} has {}", c.name, c.rows, cols_[0].name, rows));
  std::string file = "PAR1";
  struct Chunk { int64_t offset, size, num_values; };
  std::vector<Chunk> chunks;
  for (const auto& c : cols_) {
    std::string page;
    int64_t num_values = rows;
    if (c.width > 0) {  // levels: repetition 0 at each row's first element, 1 after; definition 1 throughout
      num_values = rows * c.width;
      std::vector<std::pair<uint64_t, uint8_t>> rep;
      for (int64_t r = 0; r < rows; ++r) {
        rep.push_back({1, 0});
        if (c.width > 1) rep.push_back({static_cast<uint64_t>(c.width - 1), 1});
      }
      page += levels(rep);
      page += levels({{static_cast<uint64_t>(num_values), 1}});
    }
    page += c.values;
    Thrift h;
    h.i32(1, 0);  // DATA_PAGE
    h.i32(2, static_cast<int64_t>(page.size()));
    h.i32(3, static_cast<int64_t>(page.size()));
    h.begin(5);  // DataPageHeader
    h.i32(1, num_values);
    h.i32(2, 0);  // PLAIN
    h.i32(3, 3);  // RLE
    h.i32(4, 3);  // RLE
    h.end();
    h.out += '\0';
    chunks.push_back({static_cast<int64_t>(file.size()), static_cast<int64_t>(h.out.size() + page.size()), num_values});
    file += h.out;
    file += page;
  }
  // FileMetaData
  Thrift m;
  m.i32(1, 1);
  size_t elems = 1;
  for (const auto& c : cols_) elems += c.width > 0 ? 3 : 1;
  m.list(2, 12, elems);
  m.begin_elem();
  m.str(4, "schema");
  m.i32(5, static_cast<int64_t>(cols_.size()));
  m.end();
  for (const auto& c : cols_) {
    if (c.width > 0) {
      m.begin_elem();
      m.i32(3, 0);  // REQUIRED
      m.str(4, c.name);
      m.i32(5, 1);
      m.i32(6, 3);  // LIST
      m.end();
      m.begin_elem();
      m.i32(3, 2);  // REPEATED
      m.str(4, "list");
      m.i32(5, 1);
      m.end();
      m.begin_elem();
      m.i32(1, c.type);
      m.i32(3, 0);
      m.str(4, "element");
      m.end();
    } else {
      m.begin_elem();
      m.i32(1, c.type);
      m.i32(3, 0);
      m.str(4, c.name);
      if (c.utf8) m.i32(6, 0);  // UTF8
      m.end();
    }
  }
  m.i64(3, rows);
  m.list(4, 12, 1);
  m.begin_elem();  // RowGroup
  m.list(1, 12, cols_.size());
  int64_t total = 0;
  for (size_t i = 0; i < cols_.size(); ++i) {
    const auto& c = cols_[i];
    const auto& k = chunks[i];
    total += k.size;
    m.begin_elem();  // ColumnChunk
    m.i64(2, k.offset);
    m.begin(3);  // ColumnMetaData
    m.i32(1, c.type);
    m.list(2, 5, 2);
    m.elem_i32(0);
    m.elem_i32(3);
    if (c.width > 0) {
      m.list(3, 8, 3);
      m.elem_str(c.name);
      m.elem_str("list");
      m.elem_str("element");
    } else {
      m.list(3, 8, 1);
      m.elem_str(c.name);
    }
    m.i32(4, 0);  // UNCOMPRESSED
    m.i64(5, k.num_values);
    m.i64(6, k.size);
    m.i64(7, k.size);
    m.i64(9, k.offset);
    m.end();
    m.end();
  }
  m.i64(2, total);
  m.i64(3, rows);
  m.end();
  if (!kv_.empty()) {
    m.list(5, 12, kv_.size());
    for (const auto& [k, v] : kv_) {
      m.begin_elem();
      m.str(1, k);
      m.str(2, v);
      m.end();
    }
  }
  m.str(6, "dq parquet writer");
  m.out += '\0';
  file += m.out;
  const uint32_t len = static_cast<uint32_t>(m.out.size());
  file.append(reinterpret_cast<const char*>(&len), 4);
  file += "PAR1";
  fs::atomic_write(path, file, false);
}

}  // namespace dq::exports
