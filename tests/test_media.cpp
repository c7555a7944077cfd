// imaging/media: every input kind decodes to the same normalised gray frames.
#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "burdencal/datasets/camera.h"
#include "burdencal/imaging/media.h"
#include "burdencal/io/error.h"
#include "helpers.h"

using namespace burdencal;
using namespace burdencal::imaging;

namespace {
cv::Mat Gradient(int w, int h, int frame) {
  cv::Mat m(h, w, CV_8U);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      m.at<uint8_t>(r, c) = static_cast<uint8_t>((c * 2 + r + frame * 10) % 256);
  return m;
}
}  // namespace

TEST_CASE("numbered frame sequences are read in numeric order, 8 and 16 bit", "[unit]") {
  const auto dir = test::ScratchDir("seq");
  for (int i : {10, 2, 1})
    cv::imwrite((dir / ("f" + std::to_string(i) + ".png")).string(), Gradient(64, 32, i));
  MediaInfo info;
  const auto frames = ReadAllFrames(dir.string(), &info);
  REQUIRE(frames.size() == 3);
  CHECK(info.kind == "sequence");
  CHECK(frames[2].at<float>(0, 0) == Approx(((10 * 10) % 256) / 255.0));  // f10 last
  CHECK(frames[0].at<float>(0, 0) == Approx(10 / 255.0));

  const auto d16 = test::ScratchDir("seq16");
  cv::Mat m(16, 16, CV_16U, cv::Scalar(65535 / 4));
  cv::imwrite((d16 / "a_0001.tif").string(), m);
  cv::imwrite((d16 / "a_0002.tif").string(), m);
  const auto f16 = ReadAllFrames(d16.string());
  CHECK(f16[0].at<float>(3, 3) == Approx(0.25).margin(1e-4));
}

TEST_CASE("colour JPEG frames become gray", "[unit]") {
  const auto dir = test::ScratchDir("jpg");
  cv::Mat bgr(32, 32, CV_8UC3, cv::Scalar(200, 100, 50));
  cv::imwrite((dir / "0.jpg").string(), bgr);
  cv::imwrite((dir / "1.jpg").string(), bgr);
  const auto frames = ReadAllFrames(dir.string());
  CHECK(frames[0].at<float>(10, 10) ==
        Approx((0.114 * 200 + 0.587 * 100 + 0.299 * 50) / 255).margin(0.02));
}

TEST_CASE("videos decode through FFmpeg: AVI/MJPG, MKV/FFV1, MP4/H.264", "[unit]") {
  const auto dir = test::ScratchDir("video");
  datasets::CameraOptions o;
  o.width = 64, o.height = 48, o.fps = 100;
  for (const std::string codec : {"mjpg", "ffv1"}) {
    o.codec = codec;
    datasets::MediaWriter w(dir.string(), "clip_" + codec, o);
    for (int i = 0; i < 5; ++i) w.Write(Gradient(64, 48, i));
    const std::string path = w.Close();
    MediaInfo info;
    const auto frames = ReadAllFrames(path, &info);
    CHECK(frames.size() == 5);
    CHECK(info.kind == "video");
    const double tol = codec == "ffv1" ? 1e-6 : 0.05;
    CHECK(frames[3].at<float>(20, 20) ==
          Approx(Gradient(64, 48, 3).at<uint8_t>(20, 20) / 255.0).margin(tol));
  }
  // H.264 in MP4 through the ffmpeg command line (OpenCV's writer may lack x264).
  for (int i = 0; i < 5; ++i)
    cv::imwrite((dir / ("p" + std::to_string(i) + ".png")).string(), Gradient(64, 48, i));
  const std::string cmd = "ffmpeg -loglevel error -y -framerate 25 -i " +
                          (dir / "p%d.png").string() + " -c:v libx264 -pix_fmt yuv420p " +
                          (dir / "c.mp4").string();
  REQUIRE(std::system(cmd.c_str()) == 0);
  CHECK(ReadAllFrames((dir / "c.mp4").string()).size() == 5);
}

TEST_CASE("Photron 12-bit packed MRAW is unpacked bit-exactly", "[unit]") {
  const auto dir = test::ScratchDir("mraw");
  const int w = 4, h = 2, n = 2;
  std::ofstream(dir / "c.cihx")
      << "binary preamble\n<cih><frameInfo><totalFrame>" << n
      << "</totalFrame></frameInfo><recordInfo><recordRate>1000</recordRate></recordInfo>"
      << "<imageDataInfo><resolution><width>" << w << "</width><height>" << h
      << "</height></resolution><colorInfo><bit>12</bit></colorInfo></imageDataInfo></cih>";
  std::vector<uint16_t> px(w * h * n);
  for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint16_t>((i * 517) % 4096);
  std::ofstream raw(dir / "c.mraw", std::ios::binary);
  for (size_t i = 0; i < px.size(); i += 2) {
    const uint8_t b[3] = {static_cast<uint8_t>(px[i] >> 4),
                          static_cast<uint8_t>(((px[i] & 15) << 4) | (px[i + 1] >> 8)),
                          static_cast<uint8_t>(px[i + 1] & 255)};
    raw.write(reinterpret_cast<const char*>(b), 3);
  }
  raw.close();
  MediaInfo info;
  const auto frames = ReadAllFrames((dir / "c.cihx").string(), &info);
  REQUIRE(frames.size() == 2);
  CHECK(info.bit_depth == 12);
  CHECK(info.container_fps == 1000);
  for (int k = 0; k < n; ++k)
    for (int i = 0; i < w * h; ++i)
      CHECK(frames[k].at<float>(i / w, i % w) == Approx(px[k * w * h + i] / 4095.0).margin(1e-6));
  // A truncated data file is an error naming it.
  std::filesystem::resize_file(dir / "c.mraw", 5);
  CHECK_THROWS_WITH(ReadAllFrames((dir / "c.cihx").string()), Catch::Contains("c.mraw"));
}

TEST_CASE("the real Photron clip decodes: 15 frames of 384x384", "[unit][real]") {
  MediaInfo info;
  const auto frames = ReadAllFrames(test::RealData() + "/pyMRAW/ball_12bit.cihx", &info);
  CHECK(frames.size() == 15);
  CHECK(info.width == 384);
  CHECK(info.container_fps == 30000);
  double mn, mx;
  cv::minMaxLoc(frames[0], &mn, &mx);
  CHECK(mx - mn > 0.1);
}
