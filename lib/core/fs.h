// dq/core: small file-system helpers with crash-safe writes.
#pragma once
#include <filesystem>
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

// Creates the directory (and parents); throws dq::Error naming it on failure.
void make_dirs(const stdfs::path& dir);

// fsync a file or directory by path (no-op where unsupported).
void sync_path(const stdfs::path& path);

// True if the name is a temp file made by atomic_write or by the episode writer.
bool is_temp_name(std::string_view filename);

}  // namespace dq::fs
