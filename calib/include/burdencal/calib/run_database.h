// The run database of a calibration (issue #11): every DEM run with its full inputs, seed, code
// version, observables, wall time and status, in one HDF5 file.
//
// A run is keyed by a hash of its inputs (the complete card, the experiment, the seed, the DEM
// code version), so nothing runs twice and a finished run is found again by any later fit.
// A failed or unstable run is stored as failed with its reason, never as NaN data.
// The file is rewritten whole under a temporary name and renamed after every run, so a kill -9
// at any moment loses at most the run in flight; the next fit resumes from what is there.
//
// Layout (h5dump-readable): root attributes `format` ("burdencal.runs/1") and `problem` (the
// fingerprint of what the runs calibrate: a database of another session is refused); group
// /runs with one 1-D dataset per field, row i being run i: `key`, `status` ("ok" | "failed"),
// `reason`, `inputs` (JSON), `observables` (JSON), `code_version` (strings), `seed` (int64),
// `wall_s` (double).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace burdencal::calib {

// Bumped whenever a change of sim/ or of the heap observables changes a run's numbers, so that
// stale runs are not reused (their keys change).
inline constexpr const char* kHeapDemVersion = "burdencal-heap-dem/4";

struct RunRecord {
  std::string key;
  std::string status = "ok";  // ok | failed
  std::string reason;         // why it failed
  nlohmann::json inputs;      // the complete inputs: card, experiment, seed, params
  nlohmann::json observables;
  std::string code_version = kHeapDemVersion;
  int64_t seed = 0;
  double wall_s = 0;
  bool ok() const { return status == "ok"; }
};

// FNV-1a (64 bit) of the canonical JSON text of the inputs and the code version, as 16 hex digits.
std::string RunKey(const nlohmann::json& inputs, const std::string& code_version);

class RunDatabase {
 public:
  // Opens `path` if it exists (checking its format and problem fingerprint; InputError naming
  // the file otherwise), or starts an empty database that the first Add() creates.
  RunDatabase(std::string path, std::string problem);

  const std::vector<RunRecord>& runs() const { return runs_; }
  const RunRecord* Find(const std::string& key) const;
  // Adds (or replaces, for the same key) a run and rewrites the file atomically.
  void Add(const RunRecord& run);
  // Drops every failed run and rewrites the file atomically; returns how many it dropped. A
  // failed run is reused as failed (it is not run twice); once its cause is mended (a newer
  // burdencal, a larger outlet), forgetting it lets the next fit run it again.
  int ForgetFailed();
  const std::string& path() const { return path_; }
  const std::string& problem() const { return problem_; }

  // Reads any database (for `burdencal runs`), whatever its problem.
  static RunDatabase Open(const std::string& path);

 private:
  RunDatabase() = default;
  void Load();
  void Save() const;
  std::string path_, problem_;
  std::vector<RunRecord> runs_;
};

}  // namespace burdencal::calib
