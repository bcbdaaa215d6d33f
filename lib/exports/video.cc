#include "exports/video.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace dq::exports {

namespace stdfs = std::filesystem;

VideoCodec parse_video_codec(const std::string& s, const std::string& option) {
  if (s == "h264") return VideoCodec::h264;
  if (s == "av1") return VideoCodec::av1;
  if (s == "png") return VideoCodec::png;
  throw UsageError(option + " must be h264, av1 or png (got '" + s + "')");
}

const char* to_string(VideoCodec c) {
  switch (c) {
    case VideoCodec::h264: return "h264";
    case VideoCodec::av1: return "av1";
    case VideoCodec::png: return "png";
  }
  return "?";
}

const char* video_extension(VideoCodec c) { return c == VideoCodec::png ? ".png" : ".mp4"; }

VideoWriter::VideoWriter(const stdfs::path& base, double fps, VideoCodec codec)
    : path_(base.string() + video_extension(codec)), fps_(fps), codec_(codec) {
  if (!(fps > 0)) throw UsageError(fmt::format("{}: video frame rate must be > 0 (got {})", path_.string(), fps));
}

VideoWriter::~VideoWriter() {
  if (writer_.isOpened()) {
    writer_.release();
    std::error_code ec;
    stdfs::remove(path_.string() + ".tmp.mp4", ec);  // never finished: no half file left
  }
}

void VideoWriter::write(const cv::Mat& bgr) {
  if (bgr.empty() || bgr.type() != CV_8UC3) throw Error(path_.string(), "video frames must be 8-bit BGR images");
  if (count_ == 0) size_ = bgr.size();
  else if (bgr.size() != size_)
    throw Error(path_.string(), fmt::format("video frame {} is {}x{}, the first was {}x{}", count_, bgr.cols, bgr.rows,
                                            size_.width, size_.height));
  const cv::Mat* frame = &bgr;
  if (codec_ != VideoCodec::png && (bgr.cols % 2 || bgr.rows % 2)) {
    cv::copyMakeBorder(bgr, padded_, 0, bgr.rows % 2, 0, bgr.cols % 2, cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
    frame = &padded_;
  }
  if (codec_ == VideoCodec::png) {
    const int64_t every = std::max<int64_t>(1, std::lround(fps_));  // one strip frame per second
    if (count_ % every == 0) strip_.push_back(bgr.clone());
  } else {
    if (count_ == 0) {
      const std::string tmp = path_.string() + ".tmp.mp4";
      const int fourcc = codec_ == VideoCodec::h264 ? cv::VideoWriter::fourcc('a', 'v', 'c', '1')
                                                    : cv::VideoWriter::fourcc('a', 'v', '0', '1');
      if (!writer_.open(tmp, cv::CAP_FFMPEG, fourcc, fps_, frame->size()))
        throw Error(path_.string(), fmt::format("OpenCV cannot encode {} here (its FFmpeg backend lacks the encoder); "
                                                "--video-format png writes PNG strips instead",
                                                codec_ == VideoCodec::h264 ? "H.264 (libx264)" : "AV1"));
    }
    writer_.write(*frame);
  }
  ++count_;
}

stdfs::path VideoWriter::finish() {
  if (count_ == 0) return {};
  if (codec_ == VideoCodec::png) {
    cv::Mat s;
    cv::vconcat(strip_, s);
    const std::string tmp = path_.string() + ".tmp.png";
    if (!cv::imwrite(tmp, s)) throw Error(path_.string(), "could not write the video strip");
    strip_.clear();
    stdfs::rename(tmp, path_);
  } else {
    if (!writer_.isOpened()) return {};
    writer_.release();
    const stdfs::path tmp = path_.string() + ".tmp.mp4";
    mp4_faststart(tmp);
    stdfs::rename(tmp, path_);
  }
  count_ = 0;
  return path_;
}

// ---- MP4 boxes ---------------------------------------------------------------------------

namespace {

uint32_t be32(const uint8_t* p) { return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3]; }
uint64_t be64(const uint8_t* p) { return uint64_t(be32(p)) << 32 | be32(p + 4); }
void put32(uint8_t* p, uint32_t v) {
  p[0] = uint8_t(v >> 24), p[1] = uint8_t(v >> 16), p[2] = uint8_t(v >> 8), p[3] = uint8_t(v);
}
void put64(uint8_t* p, uint64_t v) { put32(p, uint32_t(v >> 32)), put32(p + 4, uint32_t(v)); }

struct Box {
  std::string type;
  size_t begin = 0, body = 0, end = 0;  // [begin, end) the whole box, body: after the header
};

// The boxes in [begin, end) of buf; throws on a box that overruns its parent.
std::vector<Box> boxes(const std::string& buf, size_t begin, size_t end, const std::string& where) {
  std::vector<Box> out;
  const auto* b = reinterpret_cast<const uint8_t*>(buf.data());
  for (size_t p = begin; p + 8 <= end;) {
    uint64_t size = be32(b + p);
    Box x;
    x.type.assign(buf.data() + p + 4, 4);
    x.begin = p;
    x.body = p + 8;
    if (size == 1) {
      if (p + 16 > end) throw Error(where, fmt::format("MP4 box '{}' at byte {} is truncated", x.type, p));
      size = be64(b + p + 8);
      x.body = p + 16;
    } else if (size == 0) {
      size = end - p;
    }
    if (size < x.body - p || p + size > end)
      throw Error(where, fmt::format("MP4 box '{}' at byte {} overruns its container (size {})", x.type, p, size));
    x.end = p + size;
    out.push_back(x);
    p = x.end;
  }
  return out;
}

const Box* find(const std::vector<Box>& v, const char* type) {
  for (const auto& b : v)
    if (b.type == type) return &b;
  return nullptr;
}

// Exp-Golomb bit reader over an H.264 NAL unit (emulation prevention bytes removed).
struct Bits {
  std::vector<uint8_t> d;
  size_t pos = 0;
  uint32_t u(int n) {
    uint32_t v = 0;
    for (int i = 0; i < n; ++i, ++pos) {
      if (pos / 8 >= d.size()) throw std::out_of_range("sps");
      v = v << 1 | ((d[pos / 8] >> (7 - pos % 8)) & 1);
    }
    return v;
  }
  uint32_t ue() {
    int zeros = 0;
    while (u(1) == 0)
      if (++zeros > 31) throw std::out_of_range("sps");
    return (uint32_t(1) << zeros) - 1 + u(zeros);
  }
};

std::string yuv_name(int chroma, int depth) {
  const char* base = chroma == 0 ? "gray" : chroma == 1 ? "yuv420p" : chroma == 2 ? "yuv422p" : "yuv444p";
  return depth == 8 ? base : fmt::format("{}{}", base, depth);
}

// The pixel format an avcC box's first SPS declares.
std::string avcc_pix_fmt(const uint8_t* p, size_t n) {
  if (n < 8 || (p[5] & 0x1f) == 0) return "";
  const size_t len = uint32_t(p[6]) << 8 | p[7];
  if (8 + len > n || len < 4) return "";
  Bits r;
  for (size_t i = 8; i < 8 + len; ++i) {
    if (i >= 10 && p[i] == 3 && p[i - 1] == 0 && p[i - 2] == 0) continue;  // emulation prevention
    r.d.push_back(p[i]);
  }
  try {
    r.u(8);  // NAL header
    const uint32_t profile = r.u(8);
    r.u(16);  // constraint flags, level
    r.ue();   // seq_parameter_set_id
    int chroma = 1, depth = 8;
    for (uint32_t hp : {100u, 110u, 122u, 244u, 44u, 83u, 86u, 118u, 128u, 138u, 139u, 134u, 135u})
      if (profile == hp) {
        chroma = static_cast<int>(r.ue());
        if (chroma == 3) r.u(1);
        depth = static_cast<int>(r.ue()) + 8;
        break;
      }
    return yuv_name(chroma, depth);
  } catch (const std::out_of_range&) {
    return "";
  }
}

// The pixel format an av1C box declares.
std::string av1c_pix_fmt(const uint8_t* p, size_t n) {
  if (n < 3) return "";
  const int profile = p[1] >> 5;
  const bool high = p[2] & 0x40, twelve = p[2] & 0x20, mono = p[2] & 0x10;
  const int sx = (p[2] >> 3) & 1, sy = (p[2] >> 2) & 1;
  const int depth = profile == 2 && high ? (twelve ? 12 : 10) : high ? 10 : 8;
  const int chroma = mono ? 0 : sx && sy ? 1 : sx ? 2 : 3;
  return yuv_name(chroma, depth);
}

}  // namespace

Mp4Info probe_mp4(const stdfs::path& path) {
  const std::string where = path.string();
  std::string buf;
  try {
    buf = fs::read_file(path);
  } catch (const Error& e) {
    throw Error(where, std::string("cannot read the video: ") + e.what());
  }
  const auto* b = reinterpret_cast<const uint8_t*>(buf.data());
  const auto top = boxes(buf, 0, buf.size(), where);
  if (top.empty() || top[0].type != "ftyp") throw Error(where, "not an MP4 file (no ftyp box first)");
  Mp4Info info;
  const Box* moov = find(top, "moov");
  const Box* mdat = find(top, "mdat");
  if (!moov) throw Error(where, "MP4 without a moov box (an unfinished recording?)");
  info.moov_first = !mdat || moov->begin < mdat->begin;
  for (const auto& trak : boxes(buf, moov->body, moov->end, where)) {
    if (trak.type != "trak") continue;
    const auto tk = boxes(buf, trak.body, trak.end, where);
    const Box* mdia = find(tk, "mdia");
    if (!mdia) continue;
    const auto md = boxes(buf, mdia->body, mdia->end, where);
    const Box* hdlr = find(md, "hdlr");
    if (!hdlr || hdlr->end < hdlr->body + 12 || std::memcmp(b + hdlr->body + 8, "vide", 4) != 0) continue;
    if (const Box* mdhd = find(md, "mdhd"); mdhd && mdhd->end >= mdhd->body + 24) {
      const uint8_t* q = b + mdhd->body;
      const bool v1 = q[0] == 1 && mdhd->end >= mdhd->body + 36;
      const uint32_t scale = v1 ? be32(q + 20) : be32(q + 12);
      const uint64_t dur = v1 ? be64(q + 24) : be32(q + 16);
      if (scale > 0) info.duration_s = static_cast<double>(dur) / scale;
    }
    const Box* minf = find(md, "minf");
    if (!minf) throw Error(where, "MP4 video track without minf");
    const auto mi = boxes(buf, minf->body, minf->end, where);
    const Box* stbl = find(mi, "stbl");
    if (!stbl) throw Error(where, "MP4 video track without stbl");
    const auto st = boxes(buf, stbl->body, stbl->end, where);
    const Box* stsd = find(st, "stsd");
    if (!stsd || stsd->end < stsd->body + 8 + 86) throw Error(where, "MP4 video track without a sample description");
    const auto entries = boxes(buf, stsd->body + 8, stsd->end, where);
    if (entries.empty() || entries[0].end < entries[0].begin + 86) throw Error(where, "MP4 sample description is empty");
    const Box& e = entries[0];
    info.codec = e.type;
    info.width = (b[e.begin + 32] << 8) | b[e.begin + 33];
    info.height = (b[e.begin + 34] << 8) | b[e.begin + 35];
    for (const auto& c : boxes(buf, e.begin + 86, e.end, where)) {
      if (c.type == "avcC") info.pix_fmt = avcc_pix_fmt(b + c.body, c.end - c.body);
      if (c.type == "av1C") info.pix_fmt = av1c_pix_fmt(b + c.body, c.end - c.body);
    }
    if (const Box* stsz = find(st, "stsz"); stsz && stsz->end >= stsz->body + 12) info.frames = be32(b + stsz->body + 8);
    return info;
  }
  throw Error(where, "MP4 without a video track");
}

void mp4_faststart(const stdfs::path& path) {
  const std::string where = path.string();
  std::string buf = fs::read_file(path);
  const auto top = boxes(buf, 0, buf.size(), where);
  const Box* moov = find(top, "moov");
  const Box* mdat = find(top, "mdat");
  if (!moov || !mdat) throw Error(where, "MP4 without moov or mdat");
  if (moov->begin < mdat->begin) return;
  // New order: the boxes before mdat, moov, then the rest without moov. Everything from mdat
  // up to moov moves by moov's size; the chunk offsets point into mdat.
  const uint64_t shift = moov->end - moov->begin;
  std::string moov_bytes = buf.substr(moov->begin, shift);
  auto* m = reinterpret_cast<uint8_t*>(moov_bytes.data());
  std::function<void(size_t, size_t)> fix = [&](size_t begin, size_t end) {
    for (const auto& x : boxes(moov_bytes, begin, end, where)) {
      if (x.type == "trak" || x.type == "mdia" || x.type == "minf" || x.type == "stbl") fix(x.body, x.end);
      if (x.type != "stco" && x.type != "co64") continue;
      const bool wide = x.type == "co64";
      if (x.end < x.body + 8) throw Error(where, "MP4 " + x.type + " box is truncated");
      const uint32_t n = be32(m + x.body + 4);
      if (x.body + 8 + uint64_t(n) * (wide ? 8 : 4) > x.end) throw Error(where, "MP4 " + x.type + " box is truncated");
      for (uint32_t i = 0; i < n; ++i) {
        uint8_t* q = m + x.body + 8 + size_t(i) * (wide ? 8 : 4);
        if (wide) {
          put64(q, be64(q) + shift);
        } else {
          const uint64_t v = uint64_t(be32(q)) + shift;
          if (v > 0xffffffffu) throw Error(where, "MP4 too large to move its index first (32-bit chunk offsets)");
          put32(q, uint32_t(v));
        }
      }
    }
  };
  if (moov->body != moov->begin + 8) throw Error(where, "MP4 moov box with a 64-bit size is not supported");
  fix(8, moov_bytes.size());  // moov's children
  std::string out;
  out.reserve(buf.size());
  out.append(buf, 0, mdat->begin);
  out += moov_bytes;
  for (const auto& x : top)
    if (x.begin >= mdat->begin && x.begin != moov->begin) out.append(buf, x.begin, x.end - x.begin);
  fs::atomic_write(path, out, false);
}

void VideoSink::add(const std::vector<episode::CameraFrame>& images) {
  if (images.empty()) return;
  std::vector<cv::Mat> colors;
  for (auto& im : images) colors.push_back(im.color);
  cv::hconcat(colors, row_);
  writer_.write(row_);
}

}  // namespace dq::exports
