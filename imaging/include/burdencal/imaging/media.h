// Media input: video files, numbered frame sequences, single images and Photron MRAW clips.
//
// Everything the measurements read comes through MediaReader, which yields gray frames as
// CV_32F in [0, 1] whatever the source depth (8-bit video, 16-bit TIFF, 12-bit packed MRAW), so
// thresholds and noise estimates mean the same thing for every camera. Video files are decoded
// by OpenCV's FFmpeg backend (AVI/MJPG, AVI/FFV1, MP4/H.264, MKV). A directory is read as a
// sequence of image files sorted by the number in their names. A `.cihx` (or its `.mraw`) is a
// Photron FASTCAM clip (12-bit packed big-endian, or 8/16-bit). The container's frame rate is
// reported but never used for timing: the caller's --fps wins (real MP4s often lie).
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace burdencal::imaging {

struct MediaInfo {
  std::string path;
  std::string kind;  // "video", "sequence", "image", "mraw"
  int width = 0;
  int height = 0;
  int frame_count = -1;        // -1 when the container does not say
  double container_fps = 0.0;  // as stored in the file; informational only
  int bit_depth = 8;
};

class MediaReader {
 public:
  virtual ~MediaReader() = default;
  // Opens `path`; throws InputError naming the file when it is missing, unreadable, not a
  // decodable video or contains no frames.
  static std::unique_ptr<MediaReader> Open(const std::string& path);

  // Next frame as CV_32F gray in [0, 1]; false at the end. Throws InputError on a frame that
  // cannot be decoded or whose size differs from the first.
  virtual bool Next(cv::Mat& gray) = 0;
  const MediaInfo& info() const { return info_; }

 protected:
  MediaInfo info_;
};

// Reads every frame (convenience for short clips and tests).
std::vector<cv::Mat> ReadAllFrames(const std::string& path, MediaInfo* info = nullptr);

// Reads a single still (heap photos): the first frame of any media, as CV_32F gray.
cv::Mat ReadStill(const std::string& path);

// Converts an 8/16-bit or float, gray or colour image to CV_32F gray in [0, 1].
cv::Mat ToGray32(const cv::Mat& image, int bit_depth);

}  // namespace burdencal::imaging
