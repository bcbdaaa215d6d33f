// Episode writer and reader (EPISODE.md).
#include "data_formats/episode.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/hash.h"
#include "core/parallel.h"
#include "core/provenance.h"
#include "core/version.h"
#include "data_formats/internal/png.h"
#include "data_formats/internal/record.h"

namespace dq::episode {

using internal::RecordLayout;
using nlohmann::json;

namespace {

void write_all(int fd, const void* data, size_t n, const std::string& where) {
  auto* p = static_cast<const uint8_t*>(data);
  while (n > 0) {
    ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      throw Error(where, std::string("write failed: ") + std::strerror(errno));
    }
    p += w;
    n -= static_cast<size_t>(w);
  }
}

// Writes bytes to path via "<path>.tmp.<pid>" + rename.
void write_file_atomic(const stdfs::path& path, const std::vector<uint8_t>& bytes, bool sync) {
  stdfs::path tmp = path;
  tmp += ".tmp." + std::to_string(::getpid());
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error(tmp.string(), std::string("cannot create: ") + std::strerror(errno));
  try {
    write_all(fd, bytes.data(), bytes.size(), tmp.string());
  } catch (...) {
    ::close(fd);
    throw;
  }
  if (sync) ::fsync(fd);
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0)
    throw Error(path.string(), std::string("rename failed: ") + std::strerror(errno));
}

}  // namespace

// ---- Writer ------------------------------------------------------------------------------

struct Writer::Impl {
  stdfs::path dir;
  Meta meta;
  WriterOptions opt;
  RecordLayout layout;
  int fd = -1;
  int64_t frames = 0;
  double last_t = -std::numeric_limits<double>::infinity();
  bool closed = false;
  std::vector<uint8_t> rec;
  std::vector<std::vector<uint8_t>> encoded;
};

Writer::Writer(const stdfs::path& dir, Meta meta, WriterOptions opt) : impl_(std::make_unique<Impl>()) {
  auto& I = *impl_;
  I.dir = dir;
  I.opt = opt;
  if (opt.sync != "none" && opt.sync != "close" && opt.sync != "frame")
    throw UsageError("sync must be none, close or frame (got '" + opt.sync + "')");
  if (opt.png_compression < 0 || opt.png_compression > 9) throw UsageError("png compression must be 0..9");
  if (stdfs::exists(dir) && !stdfs::is_empty(dir))
    throw Error(dir.string(), "episode directory exists and is not empty (recordings are never overwritten)");
  if (meta.task.empty()) throw Error(dir.string(), "episode meta has no task name");
  if (meta.arm_dof < 0 || meta.arm_dof > 16) throw Error(dir.string(), "arm_dof out of range 0..16");
  std::set<std::string> names;
  if (meta.cameras.size() > 32) throw Error(dir.string(), "at most 32 cameras per episode");
  for (const auto& c : meta.cameras) {
    if (c.name.empty() || c.name.find('/') != std::string::npos || !names.insert(c.name).second)
      throw Error(dir.string(), "camera names must be unique, non-empty, without '/': '" + c.name + "'");
    if (c.width <= 0 || c.height <= 0) throw Error(dir.string(), "camera '" + c.name + "' has no image size");
  }
  meta.schema_version = kSchemaVersion;
  meta.dq_version = version();
  meta.created_utc = utc_now_iso8601();
  I.meta = meta;
  I.layout = RecordLayout::for_episode(meta.arm_dof, static_cast<int>(meta.cameras.size()));
  I.rec.resize(I.layout.size);

  fs::make_dirs(dir);
  for (const auto& c : meta.cameras) {
    if (c.has_color) fs::make_dirs(dir / "cameras" / c.name / "color");
    if (c.has_depth) fs::make_dirs(dir / "cameras" / c.name / "depth");
  }
  json mj = to_json(I.meta);
  mj["lowdim"] = I.layout.to_json();
  fs::atomic_write(dir / "meta.json", mj.dump(2) + "\n", true);
  I.fd = ::open((dir / "lowdim.bin").c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (I.fd < 0) throw Error((dir / "lowdim.bin").string(), std::string("cannot create: ") + std::strerror(errno));
  fs::sync_path(dir);
}

Writer::~Writer() {
  if (impl_ && impl_->fd >= 0) ::close(impl_->fd);
}

int64_t Writer::frames_written() const { return impl_->frames; }
const stdfs::path& Writer::dir() const { return impl_->dir; }
const Meta& Writer::meta() const { return impl_->meta; }

void Writer::append(const Frame& in, const std::vector<CameraFrame>& images) {
  auto& I = *impl_;
  if (I.closed) throw Error(I.dir.string(), "append after close");
  const std::string where = (I.dir / "lowdim.bin").string();
  if (static_cast<int>(in.joints.size()) != I.meta.arm_dof)
    throw Error(where, fmt::format("frame {}: {} joint values, episode has arm_dof {}", I.frames, in.joints.size(), I.meta.arm_dof));
  if (auto bad = internal::first_non_finite(in); !bad.empty())
    throw Error(where, fmt::format("frame {}: non-finite value in '{}'", I.frames, bad));
  if (!(in.t > I.last_t)) throw Error(where, fmt::format("frame {}: timestamp {} not after previous {}", I.frames, in.t, I.last_t));
  if (!images.empty() && images.size() != I.meta.cameras.size())
    throw Error(where, fmt::format("frame {}: {} camera images for {} cameras", I.frames, images.size(), I.meta.cameras.size()));

  Frame f = in;
  f.seq = I.frames;
  f.cam_mask = 0;

  // Encode and write the images first (temp + rename); the low-dim record commits the frame.
  struct Job {
    const cv::Mat* img;
    stdfs::path path;
    bool depth;
  };
  std::vector<Job> jobs;
  for (size_t c = 0; c < images.size(); ++c) {
    const auto& cam = I.meta.cameras[c];
    const auto& im = images[c];
    bool any = false;
    if (!im.color.empty()) {
      if (!cam.has_color) throw Error(where, "camera '" + cam.name + "' has no color stream");
      if (im.color.type() != CV_8UC3 || im.color.cols != cam.width || im.color.rows != cam.height)
        throw Error(where, fmt::format("frame {}: camera '{}' color must be {}x{} CV_8UC3, got {}x{} type {}", f.seq,
                                       cam.name, cam.width, cam.height, im.color.cols, im.color.rows, im.color.type()));
      jobs.push_back({&im.color, I.dir / internal::image_rel_path(cam.name, false, f.seq), false});
      any = true;
    }
    if (!im.depth.empty()) {
      if (!cam.has_depth) throw Error(where, "camera '" + cam.name + "' has no depth stream");
      if (im.depth.type() != CV_16UC1 || im.depth.cols != cam.width || im.depth.rows != cam.height)
        throw Error(where, fmt::format("frame {}: camera '{}' depth must be {}x{} CV_16UC1, got {}x{} type {}", f.seq,
                                       cam.name, cam.width, cam.height, im.depth.cols, im.depth.rows, im.depth.type()));
      jobs.push_back({&im.depth, I.dir / internal::image_rel_path(cam.name, true, f.seq), true});
      any = true;
    }
    if (any) {
      bool complete = (!cam.has_color || !im.color.empty()) && (!cam.has_depth || !im.depth.empty());
      if (!complete) throw Error(where, fmt::format("frame {}: camera '{}' needs both its streams", f.seq, cam.name));
      f.cam_mask |= 1u << c;
    }
  }
  I.encoded.resize(jobs.size());
  const bool sync_frame = I.opt.sync == "frame";
  auto encode_range = [&](int64_t b, int64_t e) {
    for (int64_t k = b; k < e; ++k) {
      try {
        internal::encode_png(*jobs[k].img, I.opt.png_compression, &I.encoded[k]);
      } catch (const Error& e) {
        throw Error(jobs[k].path.string(), e.what());
      }
      write_file_atomic(jobs[k].path, I.encoded[k], sync_frame);
    }
  };
  if (I.opt.encode_in_parallel) parallel_for(static_cast<int64_t>(jobs.size()), 1, encode_range);
  else encode_range(0, static_cast<int64_t>(jobs.size()));

  internal::encode(I.layout, f, I.rec.data());
  // One write() of one record; a torn record (killed mid-write) fails its CRC/size check.
  write_all(I.fd, I.rec.data(), I.rec.size(), where);
  if (sync_frame) ::fdatasync(I.fd);
  I.last_t = f.t;
  ++I.frames;
}

void Writer::close(const Annotations& ann) {
  auto& I = *impl_;
  if (I.closed) return;
  for (const auto& p : ann.phases)
    if (p.frame >= I.frames) throw Error(I.dir.string(), fmt::format("phase '{}' at frame {} beyond last frame", p.name, p.frame));
  bool sync = I.opt.sync != "none";
  if (sync) {
    ::fsync(I.fd);
    for (const auto& c : I.meta.cameras)
      for (const char* s : {"color", "depth"})
        if (stdfs::exists(I.dir / "cameras" / c.name / s)) fs::sync_path(I.dir / "cameras" / c.name / s);
  }
  ::close(I.fd);
  I.fd = -1;
  json aj = to_json(ann);
  aj["frames"] = I.frames;
  aj["closed_utc"] = utc_now_iso8601();
  fs::atomic_write(I.dir / "annotations.json", aj.dump(2) + "\n", sync);
  I.closed = true;
}

// ---- Episode (reader) ----------------------------------------------------------------------

Episode Episode::open(const stdfs::path& dir) {
  Episode ep;
  ep.dir_ = dir;
  stdfs::path mp = dir / "meta.json";
  if (!stdfs::exists(mp)) throw Error(mp.string(), stdfs::exists(dir) ? "missing (not an episode)" : "episode not found");
  json mj;
  try {
    mj = json::parse(fs::read_file(mp));
  } catch (const json::parse_error& e) {
    throw Error(mp.string(), fmt::format("invalid JSON at byte {}", e.byte));
  }
  ep.meta_ = meta_from_json(mj, mp.string());
  RecordLayout L = RecordLayout::from_json(mj.value("lowdim", json()), ep.meta_.arm_dof,
                                           static_cast<int>(ep.meta_.cameras.size()), ep.meta_.schema_version, mp.string());

  std::set<int64_t> excluded;
  stdfs::path rp = dir / "recovery.json";
  if (stdfs::exists(rp)) {
    try {
      json rj = json::parse(fs::read_file(rp));
      for (auto s : rj.value("excluded_seqs", std::vector<int64_t>{})) excluded.insert(s);
    } catch (const json::exception&) {
      throw Error(rp.string(), "invalid JSON");
    }
  }

  stdfs::path lp = dir / "lowdim.bin";
  std::string raw = stdfs::exists(lp) ? fs::read_file(lp) : std::string();
  if (!stdfs::exists(lp)) ep.problems_.push_back(lp.string() + ": missing");
  size_t n = raw.size() / L.size;
  auto* base = reinterpret_cast<const uint8_t*>(raw.data());
  double last_t = -std::numeric_limits<double>::infinity();
  ep.frames_.reserve(n);
  for (size_t k = 0; k < n; ++k) {
    const uint8_t* r = base + k * L.size;
    std::string at = fmt::format("{}:{}", lp.string(), k * L.size);
    auto st = internal::check(L, r);
    if (st != internal::RecordStatus::kOk) {
      ep.problems_.push_back(at + (st == internal::RecordStatus::kBadMagic ? ": bad record magic" : ": CRC mismatch"));
      continue;
    }
    Frame f;
    internal::decode(L, r, &f);
    if (f.seq != static_cast<int64_t>(k)) {
      ep.problems_.push_back(at + fmt::format(": sequence number {} at record {}", f.seq, k));
      continue;
    }
    if (excluded.count(f.seq)) continue;
    if (auto bad = internal::first_non_finite(f); !bad.empty()) {
      ep.problems_.push_back(at + ": non-finite value in '" + bad + "'");
      continue;
    }
    if (!(f.t > last_t)) {
      ep.problems_.push_back(at + fmt::format(": timestamp {} not after {}", f.t, last_t));
      continue;
    }
    last_t = f.t;
    ep.frames_.push_back(std::move(f));
  }
  if (raw.size() % L.size)
    ep.problems_.push_back(fmt::format("{}:{}: truncated record ({} of {} bytes)", lp.string(), n * L.size,
                                       raw.size() % L.size, L.size));

  stdfs::path ap = dir / "annotations.json";
  if (stdfs::exists(ap)) {
    try {
      ep.ann_ = annotations_from_json(json::parse(fs::read_file(ap)), ap.string());
    } catch (const json::parse_error& e) {
      throw Error(ap.string(), fmt::format("invalid JSON at byte {}", e.byte));
    }
    ep.closed_ = true;
  }
  return ep;
}

const Frame& Episode::frame(int64_t i) const {
  if (i < 0 || i >= num_frames())
    throw Error(dir_.string(), fmt::format("frame {} out of range (episode has {})", i, num_frames()));
  return frames_[static_cast<size_t>(i)];
}

double Episode::duration() const { return frames_.size() < 2 ? 0.0 : frames_.back().t - frames_.front().t; }

stdfs::path Episode::color_path(int64_t seq, int cam) const {
  return dir_ / internal::image_rel_path(meta_.cameras.at(cam).name, false, seq);
}
stdfs::path Episode::depth_path(int64_t seq, int cam) const {
  return dir_ / internal::image_rel_path(meta_.cameras.at(cam).name, true, seq);
}

CameraFrame Episode::images(int64_t i, int cam) const {
  const Frame& f = frame(i);
  if (cam < 0 || cam >= static_cast<int>(meta_.cameras.size()))
    throw Error(dir_.string(), fmt::format("camera {} out of range ({} cameras)", cam, meta_.cameras.size()));
  const CameraInfo& ci = meta_.cameras[cam];
  CameraFrame out;
  if (!(f.cam_mask & (1u << cam))) return out;
  auto load = [&](const stdfs::path& p, int flags, int type) {
    std::string bytes;
    try {
      bytes = fs::read_file(p);
    } catch (const Error&) {
      throw Error(p.string(), "image missing (run dq data validate)");
    }
    // The size the PNG claims, before decoding (a hostile file claiming 20000x20000 would have
    // the decoder allocate gigabytes for it).
    const internal::PngHeader h = internal::png_header(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
    if (!h.ok) throw Error(p.string(), "image is not a PNG (no PNG signature and IHDR)");
    if (static_cast<int64_t>(h.width) != ci.width || static_cast<int64_t>(h.height) != ci.height)
      throw Error(p.string(), fmt::format("image claims {}x{}, camera '{}' is {}x{}; not decoded", h.width, h.height,
                                          ci.name, ci.width, ci.height));
    cv::Mat m = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8UC1, bytes.data()), flags);
    if (m.empty()) throw Error(p.string(), "image is not a decodable PNG");
    if (m.cols != ci.width || m.rows != ci.height || m.type() != type)
      throw Error(p.string(), fmt::format("image is {}x{} type {}, expected {}x{} type {}", m.cols, m.rows, m.type(),
                                          ci.width, ci.height, type));
    return m;
  };
  if (ci.has_color) out.color = load(color_path(f.seq, cam), cv::IMREAD_COLOR, CV_8UC3);
  if (ci.has_depth) out.depth = load(depth_path(f.seq, cam), cv::IMREAD_UNCHANGED, CV_16UC1);
  return out;
}

Eigen::MatrixXd Episode::hand_states() const {
  Eigen::MatrixXd m(num_frames(), kHandDof);
  for (int64_t i = 0; i < num_frames(); ++i)
    for (int j = 0; j < kHandDof; ++j) m(i, j) = frames_[i].hand[j];
  return m;
}

Eigen::MatrixXd Episode::hand_actions() const {
  Eigen::MatrixXd m(num_frames(), kHandDof);
  for (int64_t i = 0; i < num_frames(); ++i)
    for (int j = 0; j < kHandDof; ++j) m(i, j) = frames_[i].action_hand[j];
  return m;
}

std::string Episode::content_hash() const {
  Sha256 h;
  for (const char* f : {"meta.json", "lowdim.bin", "annotations.json", "recovery.json"}) {
    stdfs::path p = dir_ / f;
    h.update(std::string(f) + "=");
    h.update(stdfs::exists(p) ? sha256_file(p.string()) : std::string("absent"));
    h.update("\n");
  }
  return h.hex();
}

// ---- derived data ----------------------------------------------------------------------------

void write_derived(const Episode& ep, const std::string& name, const std::string& npy_bytes, const json& provenance) {
  if (name.empty() || name.find('/') != std::string::npos) throw Error(ep.dir().string(), "invalid derived name '" + name + "'");
  stdfs::path d = ep.dir() / "derived";
  fs::make_dirs(d);
  json j = {{"schema", "dq.derived"},
            {"name", name},
            {"file", name + ".npy"},
            {"derived_from", {{"episode", ep.name()}, {"content_hash", ep.content_hash()}}},
            {"data_sha256", sha256_hex(npy_bytes)},
            {"dq_version", version()},
            {"created_utc", utc_now_iso8601()},
            {"provenance", provenance}};
  fs::atomic_write(d / (name + ".npy"), npy_bytes, false);
  fs::atomic_write(d / (name + ".json"), j.dump(2) + "\n", false);
}

bool has_derived(const Episode& ep, const std::string& name) {
  return stdfs::exists(ep.dir() / "derived" / (name + ".json")) && stdfs::exists(ep.dir() / "derived" / (name + ".npy"));
}

namespace {
// The derived data's .npy path after checking it is present and not stale; its recorded hash.
stdfs::path checked_derived(const Episode& ep, const std::string& name, std::string* sha) {
  stdfs::path jp = ep.dir() / "derived" / (name + ".json");
  stdfs::path np = ep.dir() / "derived" / (name + ".npy");
  if (!stdfs::exists(jp) || !stdfs::exists(np)) throw Error(np.string(), "derived data '" + name + "' not found");
  json j;
  try {
    j = json::parse(fs::read_file(jp));
  } catch (const json::exception&) {
    throw Error(jp.string(), "invalid JSON");
  }
  std::string want = j.value("derived_from", json::object()).value("content_hash", "");
  if (want != ep.content_hash())
    throw Error(jp.string(), "stale: the episode changed since '" + name + "' was derived; derive it again");
  *sha = j.value("data_sha256", "");
  return np;
}
}  // namespace

std::string read_derived(const Episode& ep, const std::string& name) {
  std::string sha;
  stdfs::path np = checked_derived(ep, name, &sha);
  std::string bytes = fs::read_file(np);
  if (sha256_hex(bytes) != sha) throw Error(np.string(), "content does not match its recorded hash");
  return bytes;
}

std::shared_ptr<const fs::MappedFile> map_derived(const Episode& ep, const std::string& name) {
  std::string sha;
  stdfs::path np = checked_derived(ep, name, &sha);
  auto m = fs::MappedFile::open(np);
  if (sha256_hex(std::string_view(m->data(), m->size())) != sha)
    throw Error(np.string(), "content does not match its recorded hash");
  return m;
}

}  // namespace dq::episode
