// Sub-pixel tracking of one particle (ball, pellet) through a clip.
//
// Two segmentations: `background` subtracts a per-pixel median of evenly spaced frames (valid
// when the particle travels more than a couple of its diameters, so every pixel shows the
// background in most samples: drop and roll videos), `threshold` splits each frame with Otsu
// (a particle that barely moves against a plain backdrop, such as the Photron clip). `auto`
// builds the background and falls back to thresholding when the particle moved too little.
// The centre is the coverage-weighted centroid of the contrast inside the blob's neighbourhood:
// weights are min(d / c, 1) with d the contrast against the background and c the core contrast,
// so edge pixels count by their partial coverage, noise averages out (weights may be negative)
// and a motion-blurred streak gives the mid-exposure position.
#pragma once

#include <string>
#include <vector>

#include "burdencal/imaging/media.h"

namespace burdencal::imaging {

struct TrackOptions {
  enum class Segmentation { kAuto, kBackground, kThreshold };
  Segmentation segmentation = Segmentation::kAuto;
  // Foreground threshold in units of the robust (MAD) noise of the background difference.
  double threshold_sigma = 6.0;
  // Smallest contrast counted as foreground, in [0, 1] intensity units (compression artefacts).
  double min_contrast = 0.04;
  // Frames kept for the median background (between this and twice this many).
  int background_samples = 25;
  // Blobs outside [min_area_px, max_area_px] (px) are ignored; max 0 means no upper bound.
  double min_area_px = 10.0;
  double max_area_px = 0.0;
  // Region of interest (x, y, width, height) in pixels; width 0 means the whole frame.
  int roi_x = 0, roi_y = 0, roi_w = 0, roi_h = 0;

  bool IsValid(std::string* error) const;
};

struct TrackPoint {
  int frame = 0;
  double t_s = 0.0;
  bool found = false;
  double x_px = 0.0, y_px = 0.0;  // image coordinates, y down, pixel centres at integers
  double area_px = 0.0;           // coverage-weighted area
  double radius_px = 0.0;         // sqrt(area / pi)
  bool touches_border = false;
};

struct Track {
  std::vector<TrackPoint> points;
  std::string segmentation;  // the one used
  double noise_sigma = 0.0;  // robust noise of the contrast image
  int width = 0, height = 0;
  cv::Mat background;  // CV_32F, empty for threshold segmentation
  int found_count() const;
};

// Tracks the particle in `path`; t_s = frame / fps. Throws InputError naming the file when the
// media is unreadable, all frames are blank, or no particle is found in any frame.
Track TrackParticle(const std::string& path, double fps, const TrackOptions& options = {});

// Frames -> track (the same algorithm on frames already in memory).
Track TrackFrames(const std::vector<cv::Mat>& frames, double fps, const TrackOptions& options,
                  const std::string& source_name);

}  // namespace burdencal::imaging
