// dq view: GET targets -> the page, its JSON and the folder's files (view.h lists them).
#include <fmt/format.h>

#include <cctype>
#include <list>
#include <map>
#include <mutex>
#include <system_error>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "data_formats/episode.h"
#include "view/internal/content.h"
#include "view/view.h"

namespace dq::view {

using nlohmann::json;

const char* kind_name(Kind k) {
  switch (k) {
    case Kind::dataset: return "dataset";
    case Kind::eval: return "eval";
    case Kind::run: return "run";
  }
  return "?";
}

Kind detect_kind(const stdfs::path& dir) {
  std::error_code ec;
  if (!stdfs::is_directory(dir, ec)) throw Error(dir.string(), "not a folder");
  if (internal::is_run_dir(dir)) return Kind::run;
  if (internal::is_eval_dir(dir)) return Kind::eval;
  if (stdfs::exists(dir / "meta.json"))
    throw Error(dir.string(), "is one episode: dq view shows its dataset (the folder above it)");
  try {
    episode::Dataset::open(dir);
    return Kind::dataset;
  } catch (const Error&) {
  }
  throw Error(dir.string(), "not a dataset, an evaluation folder (results.csv, trials/) or a run folder (run.json, "
                            "loss.csv)");
}

namespace {

Response text(int status, const std::string& body) { return {status, "text/plain; charset=utf-8", body + "\n", false}; }
Response json_response(const json& j) { return {200, "application/json", j.dump(), false}; }

std::string percent_decoded(const std::string& s, bool* ok) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '%') {
      out += s[i];
      continue;
    }
    if (i + 2 >= s.size() || !std::isxdigit(static_cast<unsigned char>(s[i + 1])) ||
        !std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      *ok = false;
      return "";
    }
    out += static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16));
    i += 2;
  }
  return out;
}

std::string content_type(const stdfs::path& p) {
  static const std::map<std::string, std::string> types = {
      {".png", "image/png"}, {".jpg", "image/jpeg"}, {".mp4", "video/mp4"}, {".webm", "video/webm"},
      {".mkv", "video/x-matroska"}, {".json", "application/json"}, {".csv", "text/csv; charset=utf-8"},
      {".md", "text/plain; charset=utf-8"}, {".txt", "text/plain; charset=utf-8"}, {".yaml", "text/plain; charset=utf-8"}};
  const auto it = types.find(p.extension().string());
  return it == types.end() ? "" : it->second;
}

std::vector<std::string> split_path(const std::string& p) {
  std::vector<std::string> parts;
  size_t i = 0;
  while (i <= p.size()) {
    size_t e = p.find('/', i);
    if (e == std::string::npos) e = p.size();
    if (e > i) parts.push_back(p.substr(i, e - i));
    i = e + 1;
  }
  return parts;
}

bool parse_index(const std::string& s, int64_t* v) {
  if (s.empty() || s.size() > 12 || s.find_first_not_of("0123456789") != std::string::npos) return false;
  *v = std::stoll(s);
  return true;
}

}  // namespace

struct Site::Impl {
  std::unique_ptr<episode::Dataset> dataset;
  internal::CloudSettings cloud;
  stdfs::path canonical_root;
  // The episodes opened last (the page asks for one episode's frames over and over).
  mutable std::mutex mu;
  mutable std::list<std::pair<size_t, std::shared_ptr<const episode::Episode>>> episodes;

  std::shared_ptr<const episode::Episode> episode(size_t i) const {
    std::lock_guard<std::mutex> lk(mu);
    for (auto it = episodes.begin(); it != episodes.end(); ++it)
      if (it->first == i) {
        episodes.splice(episodes.begin(), episodes, it);
        return episodes.front().second;
      }
    auto ep = std::make_shared<const episode::Episode>(dataset->episode(i));
    episodes.emplace_front(i, ep);
    if (episodes.size() > 8) episodes.pop_back();
    return ep;
  }

  // A file inside the folder (no "..", no backslash or NUL, and after resolving symlinks still
  // inside); 403 otherwise, 404 when it is not a file dq shows.
  Response file(const std::string& rel) const {
    if (rel.empty() || rel.find("..") != std::string::npos || rel.find('\\') != std::string::npos ||
        rel.find('\0') != std::string::npos || rel[0] == '/')
      return text(403, "refused: a path outside the folder");
    std::error_code ec;
    const stdfs::path p = stdfs::weakly_canonical(canonical_root / rel, ec);
    const std::string root = canonical_root.string() + "/";
    if (ec || p.string().rfind(root, 0) != 0) return text(403, "refused: a path outside the folder");
    if (!stdfs::is_regular_file(p, ec)) return text(404, "not found");
    const std::string type = content_type(p);
    if (type.empty()) return text(404, "not a file the page shows");
    if (stdfs::file_size(p, ec) > (uintmax_t{1} << 30)) return text(404, "too large to serve");
    return {200, type, fs::read_file(p), true};
  }

  Response dataset_route(const std::vector<std::string>& parts) const {
    int64_t i = 0, f = 0, cam = 0;
    const int64_t n = static_cast<int64_t>(dataset->episodes().size());
    if (parts.size() == 2 && parts[0] == "api" && parts[1] == "episodes")
      return json_response(internal::episode_list(*dataset));
    if (parts.size() == 3 && parts[0] == "api" && parts[1] == "episode") {
      if (!parse_index(parts[2], &i) || i >= n) return text(404, "no such episode");
      return json_response(internal::episode_json(*episode(i), cloud));
    }
    if (parts.size() == 4 && parts[0] == "api" && parts[1] == "cloud") {
      if (!parse_index(parts[2], &i) || i >= n) return text(404, "no such episode");
      const auto ep = episode(i);
      if (!parse_index(parts[3], &f) || f >= ep->num_frames()) return text(404, "no such frame");
      return {200, "application/octet-stream", internal::cloud_bytes(*ep, f, cloud), false};
    }
    if (parts.size() == 5 && parts[0] == "img") {
      if (!parse_index(parts[1], &i) || i >= n) return text(404, "no such episode");
      const auto ep = episode(i);
      if (!parse_index(parts[2], &cam) || cam >= static_cast<int64_t>(ep->meta().cameras.size()))
        return text(404, "no such camera");
      if (!parse_index(parts[3], &f) || f >= ep->num_frames()) return text(404, "no such frame");
      const auto& fr = ep->frame(f);
      if (!(fr.cam_mask >> cam & 1u)) return text(404, "no image of this camera at this frame");
      if (parts[4] == "color.png" && ep->meta().cameras[cam].has_color)
        return {200, "image/png", fs::read_file(ep->color_path(fr.seq, static_cast<int>(cam))), false};
      if (parts[4] == "depth.png") {
        std::string png = internal::depth_png(*ep, f, static_cast<int>(cam));
        if (!png.empty()) return {200, "image/png", std::move(png), false};
      }
      return text(404, "no such image");
    }
    return text(404, "not found");
  }
};

Site::Site(const stdfs::path& dir) : dir_(dir), kind_(detect_kind(dir)), impl_(std::make_unique<Impl>()) {
  impl_->canonical_root = stdfs::canonical(dir);
  if (kind_ == Kind::dataset) impl_->dataset = std::make_unique<episode::Dataset>(episode::Dataset::open(dir));
}

Site::~Site() = default;

Response Site::get(const std::string& target) const {
  std::string path = target.substr(0, target.find('?'));
  bool ok = true;
  const std::string decoded = percent_decoded(path, &ok);
  if (!ok || decoded.empty() || decoded[0] != '/') return text(400, "bad request target");
  if (decoded == "/" || decoded == "/index.html") return {200, "text/html; charset=utf-8", internal::asset_index_html()};
  if (decoded == "/app.js") return {200, "text/javascript; charset=utf-8", internal::asset_app_js()};
  if (decoded == "/style.css") return {200, "text/css; charset=utf-8", internal::asset_style_css()};
  try {
    if (decoded == "/api/summary") {
      std::string name = impl_->canonical_root.filename().string();
      return json_response({{"kind", kind_name(kind_)}, {"name", name}, {"path", dir_.string()}});
    }
    if (decoded.rfind("/file/", 0) == 0) {
      if (kind_ == Kind::dataset) return text(404, "not found");
      return impl_->file(decoded.substr(6));
    }
    if (decoded.find("..") != std::string::npos) return text(403, "refused: a path outside the folder");
    if (kind_ == Kind::eval && decoded == "/api/eval") return json_response(internal::eval_json(impl_->canonical_root));
    if (kind_ == Kind::run && decoded == "/api/run") return json_response(internal::run_json(impl_->canonical_root));
    if (kind_ == Kind::dataset) return impl_->dataset_route(split_path(decoded.substr(1)));
    return text(404, "not found");
  } catch (const Error& e) {
    log::warn("{}: {}", decoded, e.message());
    return text(500, e.message());
  } catch (const std::exception& e) {
    log::warn("{}: {}", decoded, e.what());
    return text(500, e.what());
  }
}

}  // namespace dq::view
