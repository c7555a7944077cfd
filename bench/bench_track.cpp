// Benchmark (not a test): drop-video tracking throughput on one core.
//
// Renders an 800-frame 256×768 drop video (MJPG/AVI, the virtual lab's defaults), then times, in
// one run and on one thread (cv::setNumThreads(1)): decoding alone, and the tracker's detection
// on frames already decoded. Prints frames per second for each and for the full
// `TrackParticle` call (two decodes + background + detection), as JSON.
#include <chrono>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "burdencal/datasets/lab.h"
#include "burdencal/imaging/media.h"
#include "burdencal/imaging/tracker.h"

using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
  cv::setNumThreads(1);
  const std::string dir =
      argc > 1 ? argv[1] : (std::filesystem::temp_directory_path() / "burdencal-bench").string();
  const nlohmann::json truth =
      burdencal::datasets::SynthDrop({{"cor", 0.5}, {"frames", 800}, {"seed", 1}}, dir);
  const std::string media =
      (std::filesystem::path(dir) / truth["media"].get<std::string>()).string();
  auto secs = [](Clock::time_point a) {
    return std::chrono::duration<double>(Clock::now() - a).count();
  };

  auto t0 = Clock::now();
  const auto frames = burdencal::imaging::ReadAllFrames(media);
  const double decode_s = secs(t0);

  t0 = Clock::now();
  const auto track = burdencal::imaging::TrackFrames(frames, 800, {}, media);
  const double track_s = secs(t0);

  t0 = Clock::now();
  const auto full = burdencal::imaging::TrackParticle(media, 800, {});
  const double full_s = secs(t0);

  const double n = static_cast<double>(frames.size());
  std::cout << nlohmann::json{{"frames", frames.size()},
                              {"width", frames[0].cols},
                              {"height", frames[0].rows},
                              {"threads", 1},
                              {"decode_fps", n / decode_s},
                              {"track_fps", n / track_s},
                              {"decode_and_track_fps", n / full_s},
                              {"found", track.found_count()}}
                   .dump(2)
            << "\n";
  return 0;
}
