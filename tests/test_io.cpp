// io/: atomic files, JSON errors, HDF5 round trip.
#include <catch2/catch.hpp>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "burdencal/io/h5_table.h"
#include "helpers.h"

using namespace burdencal;

TEST_CASE("atomic write replaces the file and leaves no temporary", "[unit]") {
  const auto dir = test::ScratchDir("atomic");
  const auto path = dir / "out.json";
  io::WriteJsonAtomic(path, {{"a", 1}});
  io::WriteJsonAtomic(path, {{"a", 2}});
  CHECK(io::ReadJsonFile(path)["a"] == 2);
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) (void)e, ++files;
  CHECK(files == 1);
}

TEST_CASE("a failed write keeps the earlier result", "[unit]") {
  const auto dir = test::ScratchDir("atomic-fail");
  const auto path = dir / "out.json";
  io::WriteJsonAtomic(path, {{"a", 1}});
  // A directory in the way of the temporary name makes the write fail.
  std::filesystem::create_directories(io::TempPathFor(path));
  CHECK_THROWS_AS(io::WriteJsonAtomic(path, {{"a", 2}}), InputError);
  CHECK(io::ReadJsonFile(path)["a"] == 1);
}

TEST_CASE("JSON errors name the file", "[unit]") {
  const auto dir = test::ScratchDir("json");
  std::ofstream(dir / "bad.json") << "{\"a\": ";
  try {
    io::ReadJsonFile(dir / "bad.json");
    FAIL("no exception");
  } catch (const InputError& e) {
    CHECK(std::string(e.what()).find("bad.json") != std::string::npos);
  }
  CHECK_THROWS_AS(io::ReadJsonFile(dir / "missing.json"), InputError);
}

TEST_CASE("HDF5 tables round-trip", "[unit]") {
  const auto dir = test::ScratchDir("h5");
  io::H5Table t{"track",
                {{"t_s", "s", {0.0, 0.5, 1.0}}, {"x_px", "px", {1.5, 2.5, -3.25}}},
                {{"source", "x.avi"}}};
  io::WriteH5Tables(dir / "t.h5", {t});
  const auto x = io::ReadH5Column(dir / "t.h5", "track", "x_px");
  REQUIRE(x.size() == 3);
  CHECK(x[2] == -3.25);
  CHECK_THROWS_AS(io::ReadH5Column(dir / "t.h5", "track", "nope"), InputError);
}
