#include "data_formats/validate.h"

#include <unistd.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/provenance.h"
#include "core/version.h"
#include "data_formats/episode.h"
#include "data_formats/internal/record.h"

namespace dq::episode {

using internal::RecordLayout;
using nlohmann::json;
namespace stdfs = std::filesystem;

bool ValidationReport::fatal() const {
  for (const auto& p : problems)
    if (p.severity == Severity::kFatal) return true;
  return false;
}

namespace {

// What a scan of the episode found, shared by validate() and recover().
struct Scan {
  ValidationReport report;
  bool meta_ok = false;
  Meta meta;
  RecordLayout layout;
  bool lowdim_missing = false;
  std::set<int64_t> known_excluded;     // from recovery.json
  std::set<int64_t> bad_seqs;           // records to exclude now
  std::set<int64_t> valid_seqs;         // committed, good records
  int64_t tail_bytes = 0;               // torn trailing record
  std::vector<stdfs::path> temp_files;  // orphan temp files
  std::vector<std::pair<stdfs::path, int64_t>> orphan_images;  // image files with no valid record
  bool annotations_missing = false, annotations_bad = false;
};

void add(Scan& s, std::string where, std::string what, Severity sev) {
  s.report.problems.push_back({std::move(where), std::move(what), sev});
}

struct PngInfo {
  bool ok = false;
  uint32_t width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
};

PngInfo png_header(const stdfs::path& p, uintmax_t size) {
  PngInfo info;
  if (size < 33) return info;
  std::ifstream in(p, std::ios::binary);
  unsigned char b[26];
  if (!in.read(reinterpret_cast<char*>(b), sizeof b)) return info;
  static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (std::memcmp(b, sig, 8) != 0 || std::memcmp(b + 12, "IHDR", 4) != 0) return info;
  auto be = [&](int o) { return (uint32_t(b[o]) << 24) | (uint32_t(b[o + 1]) << 16) | (uint32_t(b[o + 2]) << 8) | b[o + 3]; };
  info.width = be(16);
  info.height = be(20);
  info.bit_depth = b[24];
  info.color_type = b[25];
  info.ok = true;
  return info;
}

// Temp files anywhere in the episode (a write that did not finish), outside recovered/.
void scan_temp_files(Scan& s, const stdfs::path& dir) {
  std::error_code ec;
  for (auto it = stdfs::recursive_directory_iterator(dir, ec); it != stdfs::recursive_directory_iterator(); ++it) {
    if (it->is_directory() && it->path().filename() == "recovered") {
      it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file() && fs::is_temp_name(it->path().filename().string())) s.temp_files.push_back(it->path());
  }
  for (const auto& t : s.temp_files) add(s, t.string(), "orphan temp file (a write that did not finish)", Severity::kRecoverable);
}

// meta.json: the episode's metadata and record layout; false (a fatal problem added) when unusable.
bool scan_meta(Scan& s, const stdfs::path& dir) {
  stdfs::path mp = dir / "meta.json";
  if (!stdfs::exists(mp)) {
    add(s, mp.string(), "missing: not an episode, or its writer died before creating it", Severity::kFatal);
    return false;
  }
  if (stdfs::file_size(mp) == 0) {
    add(s, mp.string(), "zero-length file", Severity::kFatal);
    return false;
  }
  json mj;
  try {
    mj = json::parse(fs::read_file(mp));
    s.meta = meta_from_json(mj, mp.string());
    s.layout = RecordLayout::from_json(mj.value("lowdim", json()), s.meta.arm_dof, static_cast<int>(s.meta.cameras.size()),
                                       s.meta.schema_version, mp.string());
    s.meta_ok = true;
  } catch (const json::parse_error& e) {
    add(s, fmt::format("{}:{}", mp.string(), e.byte), "invalid JSON", Severity::kFatal);
    return false;
  } catch (const Error& e) {
    std::string what = e.what();
    add(s, mp.string(), what, Severity::kFatal);
    return false;
  }
  return true;
}

// recovery.json: the records a previous recovery excluded; false (a fatal problem added) when unreadable.
bool scan_recovery(Scan& s, const stdfs::path& dir) {
  stdfs::path rp = dir / "recovery.json";
  if (stdfs::exists(rp)) {
    try {
      for (auto v : json::parse(fs::read_file(rp)).value("excluded_seqs", std::vector<int64_t>{})) s.known_excluded.insert(v);
    } catch (const json::exception&) {
      add(s, rp.string(), "invalid JSON", Severity::kFatal);
      return false;
    }
  }
  return true;
}

// lowdim.bin: every record checked (magic, CRC, sequence, finite, monotonic time, camera mask);
// returns the good frames (the bad ones are in s.bad_seqs).
std::vector<Frame> scan_records(Scan& s, const stdfs::path& dir) {
  stdfs::path lp = dir / "lowdim.bin";
  std::string raw;
  if (!stdfs::exists(lp)) {
    s.lowdim_missing = true;
    add(s, lp.string(), "missing (writer died before the first frame)", Severity::kRecoverable);
  } else {
    raw = fs::read_file(lp);
  }
  const RecordLayout& L = s.layout;
  int64_t n = static_cast<int64_t>(raw.size() / L.size);
  s.report.records = n;
  s.tail_bytes = static_cast<int64_t>(raw.size() % L.size);
  if (s.tail_bytes)
    add(s, fmt::format("{}:{}", lp.string(), n * L.size),
        fmt::format("truncated record ({} of {} bytes): the frame being written when the writer stopped", s.tail_bytes, L.size),
        Severity::kRecoverable);
  double last_t = -INFINITY;
  auto* base = reinterpret_cast<const uint8_t*>(raw.data());
  std::vector<Frame> frames;
  for (int64_t k = 0; k < n; ++k) {
    const uint8_t* r = base + k * L.size;
    std::string at = fmt::format("{}:{}", lp.string(), k * L.size);
    bool known = s.known_excluded.count(k) > 0;
    auto bad = [&](const std::string& what) {
      if (!known) add(s, at, what, Severity::kRecoverable);
      s.bad_seqs.insert(k);
    };
    auto st = internal::check(L, r);
    if (st == internal::RecordStatus::kBadMagic) { bad("bad record magic (corrupted record)"); continue; }
    if (st == internal::RecordStatus::kBadCrc) { bad("CRC mismatch (corrupted record)"); continue; }
    Frame f;
    internal::decode(L, r, &f);
    if (f.seq != k) { bad(fmt::format("sequence number {} at record {}", f.seq, k)); continue; }
    if (known) { s.bad_seqs.insert(k); continue; }
    if (auto nf = internal::first_non_finite(f); !nf.empty()) { bad("non-finite value (NaN/inf) in '" + nf + "'"); continue; }
    if (!(f.t > last_t)) { bad(fmt::format("timestamp {} not after previous {} (non-monotonic)", f.t, last_t)); continue; }
    if (f.cam_mask >> s.meta.cameras.size()) { bad(fmt::format("camera mask {:#x} names cameras that do not exist", f.cam_mask)); continue; }
    last_t = f.t;
    frames.push_back(f);
  }
  return frames;
}

// What is wrong with the image at p of camera ci (depth or colour): missing, empty, not a PNG,
// the wrong size or pixel format, not decoding (with opt.decode_images); empty when nothing.
std::string image_problem(const stdfs::path& p, const CameraInfo& ci, int depth, const ValidateOptions& opt) {
  std::error_code e2;
  auto sz = stdfs::file_size(p, e2);
  std::string problem;
  if (e2) problem = "missing image of a committed frame";
  else if (sz == 0) problem = "zero-length image";
  else {
    PngInfo h = png_header(p, sz);
    int want_depth = depth ? 16 : 8, want_type = depth ? 0 : 2;
    if (!h.ok) problem = "not a PNG file";
    else if (static_cast<int>(h.width) != ci.width || static_cast<int>(h.height) != ci.height)
      problem = fmt::format("image is {}x{}, camera '{}' is {}x{}", h.width, h.height, ci.name, ci.width, ci.height);
    else if (h.bit_depth != want_depth || h.color_type != want_type)
      problem = fmt::format("PNG is {}-bit colour type {}, expected {}-bit type {}", h.bit_depth, h.color_type, want_depth, want_type);
    else if (opt.decode_images && cv::imread(p.string(), cv::IMREAD_UNCHANGED).empty())
      problem = "PNG does not decode";
  }
  return problem;
}

// Images of valid frames: present, PNG, right size and pixel format; a frame with a bad image
// goes to s.bad_seqs, the others to s.valid_seqs. Returns the images referred to (relative paths).
std::set<std::string> scan_frame_images(Scan& s, const stdfs::path& dir, const std::vector<Frame>& frames,
                                        const ValidateOptions& opt) {
  std::set<std::string> referenced;
  for (const auto& f : frames) {
    bool ok = true;
    for (size_t c = 0; c < s.meta.cameras.size(); ++c) {
      if (!(f.cam_mask & (1u << c))) continue;
      const CameraInfo& ci = s.meta.cameras[c];
      for (int depth = 0; depth < 2; ++depth) {
        if (depth ? !ci.has_depth : !ci.has_color) continue;
        std::string rel = internal::image_rel_path(ci.name, depth, f.seq);
        referenced.insert(rel);
        stdfs::path p = dir / rel;
        const std::string problem = image_problem(p, ci, depth, opt);
        if (!problem.empty()) {
          add(s, p.string(), fmt::format("{} (frame {})", problem, f.seq), Severity::kRecoverable);
          ok = false;
        }
      }
    }
    if (ok) s.valid_seqs.insert(f.seq);
    else s.bad_seqs.insert(f.seq);
  }
  return referenced;
}

// Images no valid frame refers to: the frame being written, or frames excluded above.
void scan_orphan_images(Scan& s, const stdfs::path& dir, const std::set<std::string>& referenced) {
  std::error_code ec;
  for (const auto& ci : s.meta.cameras) {
    for (const char* kind : {"color", "depth"}) {
      stdfs::path d = dir / "cameras" / ci.name / kind;
      if (!stdfs::is_directory(d)) continue;
      for (const auto& e : stdfs::directory_iterator(d, ec)) {
        std::string fn = e.path().filename().string();
        if (fs::is_temp_name(fn)) continue;
        std::string rel = "cameras/" + ci.name + "/" + kind + "/" + fn;
        if (referenced.count(rel)) continue;
        int64_t seq = -1;
        try {
          seq = std::stoll(e.path().stem().string());
        } catch (...) {
        }
        if (seq >= 0 && (s.bad_seqs.count(seq) || s.known_excluded.count(seq))) continue;  // belongs to an excluded frame
        s.orphan_images.push_back({e.path(), seq});
        add(s, e.path().string(), "image without a committed frame (the frame being written)", Severity::kRecoverable);
      }
    }
  }
}

// annotations.json: present, valid, its phases within the n records.
void scan_annotations(Scan& s, const stdfs::path& dir, int64_t n) {
  stdfs::path ap = dir / "annotations.json";
  if (!stdfs::exists(ap)) {
    s.annotations_missing = true;
    add(s, ap.string(), "missing: the writer did not close the episode", Severity::kRecoverable);
  } else {
    try {
      Annotations a = annotations_from_json(json::parse(fs::read_file(ap)), ap.string());
      for (const auto& ph : a.phases)
        if (ph.frame >= n) throw Error(ap.string(), fmt::format("phase '{}' at frame {} beyond the last record", ph.name, ph.frame));
    } catch (const json::parse_error& e) {
      s.annotations_bad = true;
      add(s, fmt::format("{}:{}", ap.string(), e.byte), "invalid JSON", Severity::kRecoverable);
    } catch (const Error& e) {
      s.annotations_bad = true;
      add(s, ap.string(), e.what(), Severity::kRecoverable);
    }
  }
}

Scan scan(const stdfs::path& dir, const ValidateOptions& opt) {
  Scan s;
  s.report.dir = dir;
  if (!stdfs::is_directory(dir)) {
    add(s, dir.string(), "not a directory", Severity::kFatal);
    return s;
  }
  scan_temp_files(s, dir);
  if (!scan_meta(s, dir)) return s;
  if (!scan_recovery(s, dir)) return s;
  const std::vector<Frame> frames = scan_records(s, dir);
  const std::set<std::string> referenced = scan_frame_images(s, dir, frames, opt);
  scan_orphan_images(s, dir, referenced);
  scan_annotations(s, dir, s.report.records);
  s.report.frames_ok = static_cast<int64_t>(s.valid_seqs.size());
  return s;
}

void move_aside(const stdfs::path& dir, const stdfs::path& file, const stdfs::path& to_root) {
  stdfs::path rel = stdfs::relative(file, dir);
  stdfs::path dst = to_root / rel;
  fs::make_dirs(dst.parent_path());
  stdfs::rename(file, dst);
}

}  // namespace

ValidationReport validate(const stdfs::path& dir, const ValidateOptions& opt) { return scan(dir, opt).report; }

RecoveryReport recover(const stdfs::path& dir) {
  Scan s = scan(dir, {});
  if (s.report.fatal()) {
    for (const auto& p : s.report.problems)
      if (p.severity == Severity::kFatal) throw Error(p.where, p.what + " (cannot recover)");
  }
  RecoveryReport rr;
  if (s.report.clean()) {
    rr.frames_kept = s.report.frames_ok;
    return rr;
  }
  std::string stamp = utc_now_iso8601();
  for (char& c : stamp)
    if (c == ':') c = '-';
  stdfs::path aside = dir / "recovered" / stamp;
  auto ensure_aside = [&] {
    fs::make_dirs(aside);
    rr.moved_to = aside;
  };
  std::set<int64_t> lost;

  if (s.lowdim_missing) {
    fs::atomic_write(dir / "lowdim.bin", "", true);
    rr.actions.push_back("created an empty lowdim.bin");
  }
  if (s.tail_bytes) {
    ensure_aside();
    stdfs::path lp = dir / "lowdim.bin";
    std::string raw = fs::read_file(lp);
    size_t keep = raw.size() - static_cast<size_t>(s.tail_bytes);
    fs::atomic_write(aside / "lowdim.tail.bin", raw.substr(keep), true);
    if (::truncate(lp.c_str(), static_cast<off_t>(keep)) != 0) throw Error(lp.string(), "cannot truncate torn record");
    lost.insert(static_cast<int64_t>(keep / s.layout.size));
    rr.actions.push_back(fmt::format("moved the torn record tail ({} bytes at offset {}) to {}", s.tail_bytes, keep,
                                     (aside / "lowdim.tail.bin").string()));
  }
  for (const auto& t : s.temp_files) {
    ensure_aside();
    move_aside(dir, t, aside);
    rr.actions.push_back("moved temp file " + stdfs::relative(t, dir).string() + " aside");
    try {
      std::string stem = t.filename().string();
      lost.insert(std::stoll(stem.substr(0, stem.find('.'))));
    } catch (...) {
    }
  }
  for (const auto& [img, seq] : s.orphan_images) {
    ensure_aside();
    move_aside(dir, img, aside);
    rr.actions.push_back("moved orphan image " + stdfs::relative(img, dir).string() + " aside");
    if (seq >= 0) lost.insert(seq);
  }
  std::set<int64_t> excluded = s.known_excluded;
  for (int64_t q : s.bad_seqs) {
    if (!s.known_excluded.count(q)) {
      lost.insert(q);
      rr.actions.push_back(fmt::format("excluded frame {} (recorded in recovery.json)", q));
    }
    excluded.insert(q);
  }
  // Temp files of images whose frame committed are not lost frames.
  for (int64_t q : s.valid_seqs) lost.erase(q);

  stdfs::path ap = dir / "annotations.json";
  if (s.annotations_bad) {
    ensure_aside();
    move_aside(dir, ap, aside);
  }
  if (s.annotations_missing || s.annotations_bad) {
    json aj = to_json(Annotations{"unknown", {}, "closed by dq data recover: the writer did not close the episode", json::object()});
    aj["frames"] = s.report.records;
    aj["closed_utc"] = utc_now_iso8601();
    fs::atomic_write(ap, aj.dump(2) + "\n", true);
    rr.actions.push_back(s.annotations_bad ? "replaced unreadable annotations.json (original moved aside), outcome unknown"
                                           : "wrote annotations.json with outcome unknown");
  }

  json rj = json::object();
  stdfs::path rp = dir / "recovery.json";
  if (stdfs::exists(rp)) rj = json::parse(fs::read_file(rp));
  rj["schema"] = "dq.recovery";
  rj["excluded_seqs"] = std::vector<int64_t>(excluded.begin(), excluded.end());
  rr.lost_seqs.assign(lost.begin(), lost.end());
  rr.frames_lost = static_cast<int64_t>(lost.size());
  rr.frames_kept = static_cast<int64_t>(s.valid_seqs.size());
  rj["events"].push_back({{"utc", utc_now_iso8601()},
                          {"dq_version", version()},
                          {"frames_lost", rr.frames_lost},
                          {"lost_seqs", rr.lost_seqs},
                          {"frames_kept", rr.frames_kept},
                          {"moved_to", rr.moved_to.empty() ? "" : stdfs::relative(rr.moved_to, dir).string()},
                          {"actions", rr.actions}});
  fs::atomic_write(rp, rj.dump(2) + "\n", true);
  return rr;
}

}  // namespace dq::episode

namespace dq::episode {

static bool looks_like_episode(const stdfs::path& d) {
  if (stdfs::exists(d / "meta.json") || stdfs::exists(d / "lowdim.bin") || stdfs::is_directory(d / "cameras")) return true;
  std::error_code ec;
  for (const auto& e : stdfs::directory_iterator(d, ec))
    if (e.path().filename().string().rfind("meta.json.tmp", 0) == 0) return true;
  return false;
}

std::vector<stdfs::path> find_episode_dirs(const stdfs::path& path) {
  if (!stdfs::exists(path)) throw Error(path.string(), "no such file or directory");
  if (!stdfs::is_directory(path)) throw Error(path.string(), "not a directory");
  if (looks_like_episode(path)) return {path};
  std::vector<stdfs::path> out;
  std::error_code ec;
  for (const auto& e : stdfs::directory_iterator(path, ec))
    if (e.is_directory() && looks_like_episode(e.path())) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  if (out.empty()) throw Error(path.string(), "no episodes here (neither an episode nor a dataset directory)");
  return out;
}

}  // namespace dq::episode
