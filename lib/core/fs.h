// dq/core: small file-system helpers with crash-safe writes.
#pragma once
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

namespace dq::fs {

namespace stdfs = std::filesystem;

// Writes `data` to `path` atomically: a temp file beside it, optional fsync, rename over.
// A crash leaves either the old file or the new one, never a torn one (the temp file,
// named "<name>.tmp.<pid>", may remain and is recognised by the validators).
void atomic_write(const stdfs::path& path, std::string_view data, bool sync = true);

// Whole file as bytes; throws dq::Error naming the file.
std::string read_file(const stdfs::path& path);

// A whole file mapped read-only into memory. Processes mapping the same file share its pages
// (the page cache), and only the pages read are loaded. Throws dq::Error naming the file.
class MappedFile {
 public:
  static std::shared_ptr<const MappedFile> open(const stdfs::path& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  const char* data() const { return static_cast<const char*>(data_); }
  size_t size() const { return size_; }

 private:
  MappedFile() = default;
  void* data_ = nullptr;
  size_t size_ = 0;
};

// Creates the directory (and parents); throws dq::Error naming it on failure.
void make_dirs(const stdfs::path& dir);

// fsync a file or directory by path (no-op where unsupported).
void sync_path(const stdfs::path& path);

// True if the name is a temp file made by atomic_write or by the episode writer.
bool is_temp_name(std::string_view filename);

}  // namespace dq::fs
