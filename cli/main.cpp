#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include "burdencal/imaging/tracker.h"
#include "burdencal/io/error.h"
int main(int, char** argv) {
  try {
    burdencal::imaging::TrackOptions o;
    if (argv[3]) { o.roi_x = atoi(argv[3]); o.roi_y = atoi(argv[4]); o.roi_w = atoi(argv[5]); o.roi_h = atoi(argv[6]); o.max_area_px = atof(argv[7]); if (argv[8]) o.segmentation = burdencal::imaging::TrackOptions::Segmentation::kBackground;}
    auto fr = burdencal::imaging::ReadAllFrames(argv[1]);
    cv::imwrite("/tmp/f0.png", fr[0]*255);
    auto t = burdencal::imaging::TrackParticle(argv[1], std::stod(argv[2]), o);
    std::cout << t.segmentation << " sigma " << t.noise_sigma << "\n";
    for (auto& p : t.points) std::cout << p.frame << " " << p.found << " " << p.x_px << " " << p.y_px << " " << p.radius_px << "\n";
  } catch (const std::exception& e) { std::cerr << e.what() << "\n"; return 1; }
}
