// Media input: see media.h.
#include "burdencal/imaging/media.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <regex>

#include "burdencal/io/error.h"

namespace fs = std::filesystem;

namespace burdencal::imaging {

cv::Mat ToGray32(const cv::Mat& image, int bit_depth) {
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    gray = image;
  }
  cv::Mat out;
  double scale = 1.0;
  switch (gray.depth()) {
    case CV_8U:
      scale = 1.0 / 255.0;
      break;
    case CV_16U:
      scale = 1.0 / ((1 << std::clamp(bit_depth, 9, 16)) - 1);
      break;
    case CV_32F:
      scale = 1.0;
      break;
    default:
      scale = 1.0;
  }
  gray.convertTo(out, CV_32F, scale);
  return out;
}

namespace {

bool IsImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".png" || ext == ".tif" || ext == ".tiff" || ext == ".jpg" || ext == ".jpeg" ||
         ext == ".bmp" || ext == ".pgm" || ext == ".ppm";
}

// Last run of digits in the file stem, for numeric ordering of frame files.
long FrameNumber(const fs::path& p) {
  static const std::regex digits("([0-9]+)(?!.*[0-9])");
  std::smatch m;
  const std::string stem = p.stem().string();
  if (std::regex_search(stem, m, digits)) return std::stol(m.str(1));
  return -1;
}

class VideoReader : public MediaReader {
 public:
  explicit VideoReader(const std::string& path) {
    cap_.open(path, cv::CAP_FFMPEG);
    if (!cap_.isOpened()) throw InputError(path, "not a decodable video (FFmpeg cannot open it)");
    info_.path = path;
    info_.kind = "video";
    info_.container_fps = cap_.get(cv::CAP_PROP_FPS);
    info_.frame_count = static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_COUNT));
    if (info_.frame_count <= 0) info_.frame_count = -1;
    cv::Mat first;
    if (!cap_.read(first) || first.empty())
      throw InputError(path, "video contains no decodable frame");
    info_.width = first.cols;
    info_.height = first.rows;
    info_.bit_depth = first.depth() == CV_16U ? 16 : 8;
    pending_ = first;
  }
  bool Next(cv::Mat& gray) override {
    cv::Mat frame;
    if (!pending_.empty()) {
      frame = pending_;
      pending_.release();
    } else if (!cap_.read(frame) || frame.empty()) {
      return false;
    }
    gray = ToGray32(frame, info_.bit_depth);
    return true;
  }

 private:
  cv::VideoCapture cap_;
  cv::Mat pending_;
};

class SequenceReader : public MediaReader {
 public:
  explicit SequenceReader(const std::string& dir) {
    for (const auto& entry : fs::directory_iterator(dir))
      if (entry.is_regular_file() && IsImageFile(entry.path())) files_.push_back(entry.path());
    if (files_.empty()) throw InputError(dir, "directory contains no image frames");
    std::sort(files_.begin(), files_.end(), [](const fs::path& a, const fs::path& b) {
      const long na = FrameNumber(a), nb = FrameNumber(b);
      return na != nb ? na < nb : a.filename() < b.filename();
    });
    info_.path = dir;
    info_.kind = files_.size() == 1 ? "image" : "sequence";
    info_.frame_count = static_cast<int>(files_.size());
    cv::Mat first = Load(files_[0]);
    info_.width = first.cols;
    info_.height = first.rows;
    // 16-bit files are read as full-range 16 bit (cameras that store 10/12-bit data in 16-bit
    // words still scale consistently frame to frame).
    info_.bit_depth = first.depth() == CV_16U ? 16 : 8;
  }
  bool Next(cv::Mat& gray) override {
    if (next_ >= files_.size()) return false;
    cv::Mat img = Load(files_[next_++]);
    if (img.cols != info_.width || img.rows != info_.height)
      throw InputError(files_[next_ - 1].string(), "frame size differs from the first frame");
    gray = ToGray32(img, info_.bit_depth);
    return true;
  }

 private:
  static cv::Mat Load(const fs::path& p) {
    cv::Mat img = cv::imread(p.string(), cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
    if (img.empty()) throw InputError(p.string(), "cannot decode image file");
    return img;
  }
  std::vector<fs::path> files_;
  size_t next_ = 0;
};

std::string XmlValue(const std::string& xml, const std::string& tag, const std::string& file) {
  const std::regex re("<" + tag + ">\\s*([^<]*?)\\s*</" + tag + ">");
  std::smatch m;
  if (!std::regex_search(xml, m, re)) throw InputError(file, "cihx header lacks <" + tag + ">");
  return m.str(1);
}

int XmlInt(const std::string& xml, const std::string& tag, const std::string& file) {
  const std::string v = XmlValue(xml, tag, file);
  try {
    return std::stoi(v);
  } catch (...) {
    throw InputError(file, "cihx field <" + tag + "> is not an integer: '" + v + "'");
  }
}

// Photron FASTCAM MRAW: raw frames, 8 or 16 bit little-endian, or 12-bit packed big-endian
// (3 bytes for 2 pixels: p0 = b0<<4 | b1>>4, p1 = (b1&15)<<8 | b2), described by a .cihx header
// whose XML lies after a short binary preamble.
class MrawReader : public MediaReader {
 public:
  explicit MrawReader(const std::string& path) {
    fs::path cihx = path, mraw = path;
    cihx.replace_extension(".cihx");
    mraw.replace_extension(".mraw");
    std::ifstream h(cihx, std::ios::binary);
    if (!h) throw InputError(cihx.string(), "cannot open Photron header (.cihx)");
    const std::string xml((std::istreambuf_iterator<char>(h)), std::istreambuf_iterator<char>());
    const std::string c = cihx.string();
    const auto img_info = xml.find("<imageDataInfo>");
    const std::string data_xml = img_info == std::string::npos ? xml : xml.substr(img_info);
    info_.width = XmlInt(data_xml, "width", c);
    info_.height = XmlInt(data_xml, "height", c);
    info_.bit_depth = XmlInt(data_xml, "bit", c);
    info_.frame_count = XmlInt(xml, "totalFrame", c);
    info_.container_fps = XmlInt(xml, "recordRate", c);
    info_.path = mraw.string();
    info_.kind = "mraw";
    if (info_.width <= 0 || info_.height <= 0 || info_.frame_count <= 0)
      throw InputError(c, "cihx header has a non-positive width, height or totalFrame");
    if (info_.bit_depth != 8 && info_.bit_depth != 12 && info_.bit_depth != 16)
      throw InputError(c, fmt::format("unsupported MRAW bit depth {}", info_.bit_depth));
    const size_t pixels = static_cast<size_t>(info_.width) * info_.height;
    frame_bytes_ = info_.bit_depth == 12 ? pixels * 3 / 2 : pixels * (info_.bit_depth / 8);
    data_.open(mraw, std::ios::binary);
    if (!data_) throw InputError(mraw.string(), "cannot open Photron data file (.mraw)");
    data_.seekg(0, std::ios::end);
    const auto size = static_cast<size_t>(data_.tellg());
    data_.seekg(0);
    if (size < frame_bytes_ * info_.frame_count)
      throw InputError(mraw.string(),
                       fmt::format("file holds {} bytes, header promises {} frames of {} bytes",
                                   size, info_.frame_count, frame_bytes_));
    buffer_.resize(frame_bytes_);
  }
  bool Next(cv::Mat& gray) override {
    if (next_ >= info_.frame_count) return false;
    data_.read(reinterpret_cast<char*>(buffer_.data()), static_cast<std::streamsize>(frame_bytes_));
    if (!data_) throw InputError(info_.path, fmt::format("frame {} is truncated", next_));
    ++next_;
    cv::Mat raw(info_.height, info_.width, info_.bit_depth == 8 ? CV_8U : CV_16U);
    if (info_.bit_depth == 8) {
      std::copy(buffer_.begin(), buffer_.end(), raw.ptr<uint8_t>());
    } else if (info_.bit_depth == 16) {
      auto* out = raw.ptr<uint16_t>();
      for (size_t i = 0; i < frame_bytes_ / 2; ++i)
        out[i] = static_cast<uint16_t>(buffer_[2 * i] | (buffer_[2 * i + 1] << 8));
    } else {
      auto* out = raw.ptr<uint16_t>();
      const size_t pairs = raw.total() / 2;
      for (size_t k = 0; k < pairs; ++k) {
        const uint8_t b0 = buffer_[3 * k], b1 = buffer_[3 * k + 1], b2 = buffer_[3 * k + 2];
        out[2 * k] = static_cast<uint16_t>((b0 << 4) | (b1 >> 4));
        out[2 * k + 1] = static_cast<uint16_t>(((b1 & 0x0F) << 8) | b2);
      }
    }
    raw.convertTo(gray, CV_32F, 1.0 / ((1 << info_.bit_depth) - 1));
    return true;
  }

 private:
  std::ifstream data_;
  size_t frame_bytes_ = 0;
  std::vector<uint8_t> buffer_;
  int next_ = 0;
};

bool HasExtension(const std::string& path, const char* ext) {
  std::string e = fs::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), ::tolower);
  return e == ext;
}

}  // namespace

std::unique_ptr<MediaReader> MediaReader::Open(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path, "no such file or directory");
  if (fs::is_directory(path, ec)) return std::make_unique<SequenceReader>(path);
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw InputError(path, "file is not readable");
    char c;
    if (!probe.get(c)) throw InputError(path, "file is empty");
  }
  if (HasExtension(path, ".cihx") || HasExtension(path, ".mraw"))
    return std::make_unique<MrawReader>(path);
  if (IsImageFile(path)) {
    // A single still: a one-frame sequence of that file.
    struct Single : public MediaReader {
      explicit Single(const std::string& p) {
        img = cv::imread(p, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
        if (img.empty()) throw InputError(p, "cannot decode image file");
        info_ = {p, "image", img.cols, img.rows, 1, 0.0, img.depth() == CV_16U ? 16 : 8};
      }
      bool Next(cv::Mat& gray) override {
        if (done) return false;
        done = true;
        gray = ToGray32(img, info_.bit_depth);
        return true;
      }
      cv::Mat img;
      bool done = false;
    };
    return std::make_unique<Single>(path);
  }
  return std::make_unique<VideoReader>(path);
}

std::vector<cv::Mat> ReadAllFrames(const std::string& path, MediaInfo* info) {
  auto reader = MediaReader::Open(path);
  std::vector<cv::Mat> frames;
  cv::Mat f;
  while (reader->Next(f)) frames.push_back(f.clone());
  if (info) *info = reader->info();
  if (frames.empty()) throw InputError(path, "media contains no frames");
  return frames;
}

cv::Mat ReadStill(const std::string& path) {
  auto reader = MediaReader::Open(path);
  cv::Mat f;
  if (!reader->Next(f)) throw InputError(path, "media contains no frames");
  return f;
}

}  // namespace burdencal::imaging
