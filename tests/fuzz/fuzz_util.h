// Shared helpers of the fuzz harnesses (tests/fuzz/<name>_fuzz.cc; docs/fuzzing.md).
//
// Each harness defines LLVMFuzzerTestOneInput(): it hands the bytes to one of dq's parsers and
// returns normally when the parser accepts them or refuses them with dq::Error (a clean refusal).
// Anything else — a crash, a sanitizer report, another exception escaping, a hang, an unbounded
// allocation, or a property the harness checks failing (DQ_FUZZ_CHECK) — is a finding.
#pragma once
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

// A property of the parser's output that must hold for every input: abort (a finding) if not.
#define DQ_FUZZ_CHECK(cond)                                                                  \
  do {                                                                                       \
    if (!(cond)) {                                                                           \
      std::fprintf(stderr, "%s:%d: fuzz property failed: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                                          \
    }                                                                                        \
  } while (0)

namespace dq::fuzz {

inline std::string bytes(const uint8_t* data, size_t size) { return std::string(reinterpret_cast<const char*>(data), size); }

// A scratch directory of this process (under $TMPDIR, else /tmp), created once, removed at exit.
inline const std::filesystem::path& scratch_dir() {
  static const std::filesystem::path dir = [] {
    const char* t = std::getenv("TMPDIR");
    std::filesystem::path d = std::filesystem::path(t && *t ? t : "/tmp") / ("dq_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch_dir(), ec);
    });
    return d;
  }();
  return dir;
}

inline void write_file(const std::filesystem::path& p, const std::string& content) {
  std::filesystem::create_directories(p.parent_path());
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(content.data(), static_cast<std::streamsize>(content.size()));
}

// A directory tree packed into one input: chunks, each introduced by a line "@@dq:<relative
// path>\n" and running to the next such line (or the end). Bytes before the first marker are
// ignored. Paths are kept only if made of [A-Za-z0-9_.-] components (no "..", no absolute
// paths, at most 4 deep), so an input never writes outside the directory it is unpacked into.
inline std::vector<std::pair<std::string, std::string>> unpack_tree(const std::string& in) {
  static const std::string kMark = "@@dq:";
  std::vector<std::pair<std::string, std::string>> files;
  size_t pos = 0;
  if (in.rfind(kMark, 0) != 0) {
    pos = in.find("\n" + kMark);
    if (pos == std::string::npos) return files;
    ++pos;  // the marker after the newline
  }
  while (pos != std::string::npos && pos < in.size()) {
    const size_t name_begin = pos + kMark.size();
    const size_t name_end = in.find('\n', name_begin);
    if (name_end == std::string::npos) break;
    const std::string name = in.substr(name_begin, name_end - name_begin);
    const size_t next = in.find("\n" + kMark, name_end + 1);
    const size_t body_end = next == std::string::npos ? in.size() : next;
    std::string body = in.substr(name_end + 1, body_end - (name_end + 1));
    bool ok = !name.empty() && name.size() < 128 && name.front() != '/';
    int depth = 1;
    for (size_t i = 0; ok && i < name.size(); ++i) {
      const char c = name[i];
      if (c == '/') {
        ++depth;
        ok = i + 1 < name.size() && name[i + 1] != '/';
      } else {
        ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
      }
    }
    ok = ok && depth <= 4 && name.find("..") == std::string::npos;
    if (ok) files.emplace_back(name, std::move(body));
    pos = next == std::string::npos ? next : next + 1;
  }
  return files;
}

// Empties `dir` and writes the files of unpack_tree(in) into it.
inline void unpack_into(const std::filesystem::path& dir, const std::string& in) {
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  std::filesystem::create_directories(dir);
  for (const auto& [name, body] : unpack_tree(in)) {
    if (std::filesystem::is_directory(dir / name)) continue;
    write_file(dir / name, body);
  }
}

}  // namespace dq::fuzz
