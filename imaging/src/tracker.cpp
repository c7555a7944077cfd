// Sub-pixel particle tracking: see tracker.h.
#include "burdencal/imaging/tracker.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "burdencal/io/error.h"

namespace burdencal::imaging {

bool TrackOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* msg) {
    if (error) *error = msg;
    return false;
  };
  if (!(threshold_sigma > 0)) return fail("threshold_sigma must be > 0");
  if (!(min_contrast >= 0 && min_contrast < 1)) return fail("min_contrast must be in [0, 1)");
  if (background_samples < 3) return fail("background_samples must be >= 3");
  if (!(min_area_px >= 1)) return fail("min_area_px must be >= 1");
  if (!(max_area_px == 0 || max_area_px >= min_area_px))
    return fail("max_area_px must be 0 (no limit) or >= min_area_px");
  if (roi_w < 0 || roi_h < 0 || roi_x < 0 || roi_y < 0) return fail("roi must be non-negative");
  return true;
}

int Track::found_count() const {
  return static_cast<int>(
      std::count_if(points.begin(), points.end(), [](const TrackPoint& p) { return p.found; }));
}

namespace {

// Keeps an evenly spaced subset of a stream of unknown length: when full, drops every other
// kept frame and doubles the stride.
class FrameReservoir {
 public:
  explicit FrameReservoir(int capacity) : capacity_(2 * capacity) {}
  void Offer(int index, const cv::Mat& frame) {
    if (index % stride_ != 0) return;
    frames_.push_back(frame.clone());
    if (static_cast<int>(frames_.size()) >= capacity_) {
      std::vector<cv::Mat> kept;
      for (size_t i = 0; i < frames_.size(); i += 2) kept.push_back(frames_[i]);
      frames_.swap(kept);
      stride_ *= 2;
    }
  }
  const std::vector<cv::Mat>& frames() const { return frames_; }

 private:
  int capacity_;
  int stride_ = 1;
  std::vector<cv::Mat> frames_;
};

cv::Mat MedianImage(const std::vector<cv::Mat>& frames) {
  CV_Assert(!frames.empty());
  const int rows = frames[0].rows, cols = frames[0].cols;
  cv::Mat out(rows, cols, CV_32F);
  std::vector<float> v(frames.size());
  const size_t mid = v.size() / 2;
  for (int r = 0; r < rows; ++r) {
    std::vector<const float*> ptrs(frames.size());
    for (size_t k = 0; k < frames.size(); ++k) ptrs[k] = frames[k].ptr<float>(r);
    float* o = out.ptr<float>(r);
    for (int c = 0; c < cols; ++c) {
      for (size_t k = 0; k < frames.size(); ++k) v[k] = ptrs[k][c];
      std::nth_element(v.begin(), v.begin() + mid, v.end());
      o[c] = v[mid];
    }
  }
  return out;
}

// Robust standard deviation (1.4826 MAD) of a sample of pixels of `img`.
double RobustSigma(const cv::Mat& img) {
  std::vector<float> v;
  v.reserve(img.total() / 7 + 1);
  const size_t n = img.total();
  const float* p = img.ptr<float>();
  CV_Assert(img.isContinuous());
  for (size_t i = 0; i < n; i += 7) v.push_back(p[i]);
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  const float med = v[v.size() / 2];
  for (auto& x : v) x = std::abs(x - med);
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return 1.4826 * v[v.size() / 2];
}

// The contrast image d (particle positive) and a foreground mask for one frame.
struct Contrast {
  cv::Mat d;     // CV_32F
  cv::Mat mask;  // CV_8U
  double c_core = 0;
};

class Detector {
 public:
  Detector(const TrackOptions& opt, cv::Mat background, double polarity, double sigma)
      : opt_(opt), bg_(std::move(background)), polarity_(polarity), sigma_(sigma) {}

  // `window` (optional) narrows the search to where the particle is predicted to be.
  TrackPoint Detect(const cv::Mat& frame_full, int index, double fps,
                    const cv::Rect& window = cv::Rect()) const {
    TrackPoint p;
    p.frame = index;
    p.t_s = index / fps;
    const cv::Rect roi = window.area() > 0 ? (Roi(frame_full) & window) : Roi(frame_full);
    if (roi.area() == 0) return p;
    const cv::Mat frame = frame_full(roi);
    cv::Mat d;
    double thresh = 0;
    if (!bg_.empty()) {
      cv::subtract(frame, bg_(roi), d);
      if (polarity_ < 0) d = -d;
      thresh = std::max(opt_.threshold_sigma * sigma_, opt_.min_contrast);
    } else {
      // Otsu on an 8-bit copy; the particle is the darker class when polarity < 0.
      cv::Mat u8;
      frame.convertTo(u8, CV_8U, 255.0);
      cv::Mat bin;
      const double t = cv::threshold(u8, bin, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU) / 255.0;
      // Levels of the two classes (medians approximated by means) give the reference contrast.
      const cv::Scalar hi = cv::mean(frame, bin);
      cv::Mat inv;
      cv::bitwise_not(bin, inv);
      const cv::Scalar lo = cv::mean(frame, inv);
      const double back = polarity_ < 0 ? hi[0] : lo[0];
      d = polarity_ < 0 ? (back - frame) : (frame - back);
      thresh = std::abs(back - t);
    }
    cv::Mat mask = d > thresh;
    cv::Mat labels, stats, centroids;
    const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
    int best = -1;
    double best_score = 0;
    for (int i = 1; i < n; ++i) {
      const int area = stats.at<int>(i, cv::CC_STAT_AREA);
      if (area < opt_.min_area_px) continue;
      if (opt_.max_area_px > 0 && area > opt_.max_area_px) continue;
      const int w = stats.at<int>(i, cv::CC_STAT_WIDTH), h = stats.at<int>(i, cv::CC_STAT_HEIGHT);
      // Prefer large compact blobs: area times fill of the bounding box.
      const double score = area * (static_cast<double>(area) / (w * h));
      if (score > best_score) {
        best_score = score;
        best = i;
      }
    }
    if (best < 0) return p;
    const int bx = stats.at<int>(best, cv::CC_STAT_LEFT), by = stats.at<int>(best, cv::CC_STAT_TOP);
    const int bw = stats.at<int>(best, cv::CC_STAT_WIDTH),
              bh = stats.at<int>(best, cv::CC_STAT_HEIGHT);
    const int margin = 3;
    const cv::Rect box = cv::Rect(bx - margin, by - margin, bw + 2 * margin, bh + 2 * margin) &
                         cv::Rect(0, 0, d.cols, d.rows);
    const cv::Rect full_roi = Roi(frame_full);
    p.touches_border = bx + roi.x <= full_roi.x || by + roi.y <= full_roi.y ||
                       bx + bw + roi.x >= full_roi.x + full_roi.width ||
                       by + bh + roi.y >= full_roi.y + full_roi.height;
    // A blob cut by the search window is re-detected on the full region by the caller.
    p.touches_border |=
        window.area() > 0 && (bx == 0 || by == 0 || bx + bw >= d.cols || by + bh >= d.rows);
    // Core contrast: a high percentile of d inside the blob.
    std::vector<float> inside;
    inside.reserve(static_cast<size_t>(stats.at<int>(best, cv::CC_STAT_AREA)));
    for (int r = by; r < by + bh; ++r) {
      const int* lab = labels.ptr<int>(r);
      const float* dr = d.ptr<float>(r);
      for (int c = bx; c < bx + bw; ++c)
        if (lab[c] == best) inside.push_back(dr[c]);
    }
    const size_t k = static_cast<size_t>(0.9 * (inside.size() - 1));
    std::nth_element(inside.begin(), inside.begin() + k, inside.end());
    const double c_core = 0.8 * inside[k];
    if (!(c_core > 0)) return p;
    // Weighted centroid over the box; pixels of other blobs are excluded.
    double sw = 0, sx = 0, sy = 0;
    for (int r = box.y; r < box.y + box.height; ++r) {
      const int* lab = labels.ptr<int>(r);
      const float* dr = d.ptr<float>(r);
      for (int c = box.x; c < box.x + box.width; ++c) {
        if (lab[c] != 0 && lab[c] != best) continue;
        const double w = std::min(dr[c] / c_core, 1.0);
        sw += w;
        sx += w * c;
        sy += w * r;
      }
    }
    if (!(sw > 0)) return p;
    p.found = true;
    p.x_px = sx / sw + roi.x;
    p.y_px = sy / sw + roi.y;
    p.area_px = sw;
    p.radius_px = std::sqrt(sw / M_PI);
    return p;
  }

  cv::Rect Roi(const cv::Mat& frame) const {
    const cv::Rect full(0, 0, frame.cols, frame.rows);
    if (opt_.roi_w == 0 || opt_.roi_h == 0) return full;
    return cv::Rect(opt_.roi_x, opt_.roi_y, opt_.roi_w, opt_.roi_h) & full;
  }

 private:
  const TrackOptions& opt_;
  cv::Mat bg_;
  double polarity_;
  double sigma_;
};

// Particle polarity (+1 brighter than the background, -1 darker) from the strongest deviation
// of the samples from the background.
double PolarityFromSamples(const std::vector<cv::Mat>& samples, const cv::Mat& bg) {
  double pos = 0, neg = 0;
  for (const auto& s : samples) {
    cv::Mat d = s - bg;
    double mn, mx;
    cv::minMaxLoc(d, &mn, &mx);
    pos += mx;
    neg -= mn;
  }
  return pos >= neg ? 1.0 : -1.0;
}

// Polarity for thresholding: the particle is the minority Otsu class.
double PolarityFromOtsu(const cv::Mat& frame) {
  cv::Mat u8, bin;
  frame.convertTo(u8, CV_8U, 255.0);
  cv::threshold(u8, bin, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  return cv::countNonZero(bin) * 2 < static_cast<int>(bin.total()) ? 1.0 : -1.0;
}

struct Plan {
  cv::Mat background;
  double polarity = -1;
  double sigma = 0;
  std::string segmentation;
};

Plan MakePlan(const std::vector<cv::Mat>& samples, double blank_range, const TrackOptions& opt,
              const std::string& source, double fps) {
  if (samples.empty()) throw InputError(source, "media contains no frames");
  if (blank_range < 1e-3) throw InputError(source, "all frames are blank (no contrast)");
  Plan plan;
  using Seg = TrackOptions::Segmentation;
  if (opt.segmentation != Seg::kThreshold && samples.size() >= 3) {
    plan.background = MedianImage(samples);
    plan.polarity = PolarityFromSamples(samples, plan.background);
    std::vector<float> sig;
    for (size_t i = 0; i < samples.size(); i += std::max<size_t>(1, samples.size() / 5))
      sig.push_back(static_cast<float>(RobustSigma(samples[i] - plan.background)));
    std::sort(sig.begin(), sig.end());
    plan.sigma = std::max(sig[sig.size() / 2], 1e-4f);
    plan.segmentation = "background";
    if (opt.segmentation == Seg::kAuto) {
      // The median shows the background only where the particle sat in fewer than half of the
      // samples: require the detections to span more than 2.5 particle diameters.
      Detector det(opt, plan.background, plan.polarity, plan.sigma);
      std::vector<double> xs, ys, rs;
      for (size_t i = 0; i < samples.size(); ++i) {
        const TrackPoint p = det.Detect(samples[i], static_cast<int>(i), fps);
        if (!p.found) continue;
        xs.push_back(p.x_px), ys.push_back(p.y_px), rs.push_back(p.radius_px);
      }
      // ... and a polluted median shows up as blobs whose size varies from frame to frame.
      // Robust statistics: a few wrong detections (a hand in the view) must not decide.
      auto quantile = [](std::vector<double> v, double q) {
        std::sort(v.begin(), v.end());
        return v[static_cast<size_t>(q * (v.size() - 1))];
      };
      if (rs.size() < 3)
        throw InputError(source,
                         "no particle found: nothing moves against the background "
                         "(use --segment threshold for a still particle)");
      bool ok = true;
      {
        const double rmed = quantile(rs, 0.5);
        std::vector<double> dev;
        for (double r : rs) dev.push_back(std::abs(r - rmed));
        const double rcv = 1.4826 * quantile(dev, 0.5) / rmed;
        const double span = std::hypot(quantile(xs, 0.9) - quantile(xs, 0.1),
                                       quantile(ys, 0.9) - quantile(ys, 0.1));
        ok = span >= 2.5 * 2.0 * rmed && rcv <= 0.3;
      }
      if (!ok) {
        plan.background.release();
        plan.segmentation = "threshold";
      }
    }
  } else {
    plan.segmentation = "threshold";
  }
  if (plan.background.empty()) {
    plan.polarity = PolarityFromOtsu(samples[samples.size() / 2]);
    plan.sigma = 0;
  }
  return plan;
}

double FrameRange(const cv::Mat& f) {
  double mn, mx;
  cv::minMaxLoc(f, &mn, &mx);
  return mx - mn;
}

// Detection with a search window around the position predicted from the last two detections
// (constant velocity), falling back to the whole region when the window misses or cuts the
// particle. Same results as a full search whenever the particle is inside the window.
class PredictiveTracker {
 public:
  PredictiveTracker(const Detector& det, double fps) : det_(det), fps_(fps) {}
  TrackPoint Next(const cv::Mat& frame, int index) {
    if (last_.size() == 2) {
      const TrackPoint& a = last_[0];
      const TrackPoint& b = last_[1];
      const double steps = static_cast<double>(index - b.frame) / std::max(1, b.frame - a.frame);
      const double px = b.x_px + (b.x_px - a.x_px) * steps, py = b.y_px + (b.y_px - a.y_px) * steps;
      const double speed = std::hypot(b.x_px - a.x_px, b.y_px - a.y_px);
      const int half = static_cast<int>(4 * b.radius_px + speed + 12);
      const cv::Rect win(static_cast<int>(px) - half, static_cast<int>(py) - half, 2 * half,
                         2 * half);
      TrackPoint p = det_.Detect(frame, index, fps_, win);
      const bool cut = p.found && p.touches_border;
      if (p.found && !cut) return Remember(p);
    }
    return Remember(det_.Detect(frame, index, fps_));
  }

 private:
  TrackPoint Remember(const TrackPoint& p) {
    if (p.found) {
      if (last_.size() == 2) last_.erase(last_.begin());
      last_.push_back(p);
    }
    return p;
  }
  const Detector& det_;
  double fps_;
  std::vector<TrackPoint> last_;
};

void RequireFound(const Track& t, const std::string& source) {
  if (t.found_count() == 0) throw InputError(source, "no particle found in any frame");
}

}  // namespace

namespace {

void ValidateTrackInputs(const TrackOptions& options, double fps, const std::string& source) {
  std::string err;
  if (!options.IsValid(&err)) throw InputError(source, "track options: " + err);
  if (!(fps > 0) || !std::isfinite(fps))
    throw InputError(source, fmt::format("--fps must be > 0 (got {})", fps));
}

// Plans the segmentation from the sampled frames, then detects in every frame that `next`
// yields (the frames in memory, or a second decode of the file).
template <typename NextFrame>
Track TrackWithSamples(const FrameReservoir& res, const TrackOptions& options, double fps,
                       const std::string& source, int width, int height, NextFrame&& next) {
  double range = 0;  // blank clips: the evenly spaced samples tell
  for (const auto& f : res.frames()) range = std::max(range, FrameRange(f));
  const Plan plan = MakePlan(res.frames(), range, options, source, fps);
  const Detector det(options, plan.background, plan.polarity, plan.sigma);
  Track t;
  t.segmentation = plan.segmentation;
  t.noise_sigma = plan.sigma;
  t.background = plan.background;
  t.width = width;
  t.height = height;
  PredictiveTracker pt(det, fps);
  cv::Mat f;
  for (int i = 0; next(f); ++i) t.points.push_back(pt.Next(f, i));
  RequireFound(t, source);
  return t;
}

}  // namespace

Track TrackFrames(const std::vector<cv::Mat>& frames, double fps, const TrackOptions& options,
                  const std::string& source_name) {
  ValidateTrackInputs(options, fps, source_name);
  FrameReservoir res(options.background_samples);
  for (size_t i = 0; i < frames.size(); ++i) res.Offer(static_cast<int>(i), frames[i]);
  size_t k = 0;
  return TrackWithSamples(res, options, fps, source_name, frames.empty() ? 0 : frames[0].cols,
                          frames.empty() ? 0 : frames[0].rows, [&](cv::Mat& f) {
                            if (k >= frames.size()) return false;
                            f = frames[k++];
                            return true;
                          });
}

Track TrackParticle(const std::string& path, double fps, const TrackOptions& options) {
  ValidateTrackInputs(options, fps, path);
  // Pass 1: sample the background; pass 2: detect. Two decodes keep memory bounded.
  FrameReservoir res(options.background_samples);
  {
    auto reader = MediaReader::Open(path);
    cv::Mat f;
    int i = 0;
    while (reader->Next(f)) res.Offer(i++, f);
  }
  auto reader = MediaReader::Open(path);
  return TrackWithSamples(res, options, fps, path, reader->info().width, reader->info().height,
                          [&](cv::Mat& f) { return reader->Next(f); });
}

}  // namespace burdencal::imaging
