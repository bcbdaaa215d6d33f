// dq/exports: a small Parquet writer (Debian has no Arrow): one row group, one uncompressed data
// page per column, PLAIN values, RLE levels, the Thrift-compact footer. Columns: int64, float32,
// float64, UTF-8 strings, and fixed-length lists of float32 / float64 (the standard 3-level LIST,
// as Arrow writes a list<float>). Enough for LeRobot's per-episode files; readers: pyarrow,
// hyparquet, DuckDB.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace dq::exports {

class ParquetWriter {
 public:
  void add_int64(const std::string& name, std::vector<int64_t> v);
  void add_float(const std::string& name, std::vector<float> v);
  void add_double(const std::string& name, std::vector<double> v);
  void add_string(const std::string& name, std::vector<std::string> v);
  // rows x width values, row-major; each row becomes a list of `width` elements.
  void add_float_list(const std::string& name, std::vector<float> v, int width);
  void add_double_list(const std::string& name, std::vector<double> v, int width);
  void set_metadata(const std::string& key, const std::string& value) { kv_.push_back({key, value}); }
  // Writes the file atomically; every column must have the same number of rows. Throws dq::Error.
  void write(const std::filesystem::path& path) const;

 private:
  struct Column {
    std::string name;
    int type;        // Parquet physical type: 2 INT64, 4 FLOAT, 5 DOUBLE, 6 BYTE_ARRAY
    int width = 0;   // > 0: a list column of this many elements per row
    bool utf8 = false;
    int64_t rows = 0;
    std::string values;  // PLAIN-encoded
  };
  std::vector<Column> cols_;
  std::vector<std::pair<std::string, std::string>> kv_;
};

}  // namespace dq::exports
