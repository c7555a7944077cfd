// HDF5 run database: see run_database.h.
#include "burdencal/calib/run_database.h"

#include <fmt/format.h>
#include <hdf5.h>

#include <algorithm>
#include <filesystem>

#include "burdencal/io/atomic_file.h"
#include "burdencal/io/error.h"
#include "h5_util.h"

namespace burdencal::calib {
using namespace h5;  // the helpers read as HDF5 calls

std::string RunKey(const nlohmann::json& inputs, const std::string& code_version) {
  // nlohmann::json keeps object keys sorted, so dump() is canonical.
  const std::string text = inputs.dump() + "\n" + code_version;
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) h = (h ^ c) * 1099511628211ull;
  return fmt::format("{:016x}", h);
}

namespace {

std::vector<std::string> ReadStrings(hid_t group, const char* name, const std::string& file) {
  if (H5Lexists(group, name, H5P_DEFAULT) <= 0)
    throw InputError(file, fmt::format("/runs/{} is missing", name));
  H5Id ds(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  const hsize_t n = Length(ds);
  H5Id type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, H5T_VARIABLE);
  std::vector<char*> p(n, nullptr);
  if (n && H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, p.data()) < 0)
    throw InputError(file, fmt::format("/runs/{} cannot be read", name));
  std::vector<std::string> out;
  for (char* s : p) out.emplace_back(s ? s : ""), H5free_memory(s);
  return out;
}

template <class T>
std::vector<T> ReadNumbers(hid_t group, const char* name, hid_t type, const std::string& file) {
  if (H5Lexists(group, name, H5P_DEFAULT) <= 0)
    throw InputError(file, fmt::format("/runs/{} is missing", name));
  H5Id ds(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  std::vector<T> v(Length(ds));
  if (!v.empty() && H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
    throw InputError(file, fmt::format("/runs/{} cannot be read", name));
  return v;
}

}  // namespace

RunDatabase::RunDatabase(std::string path, std::string problem)
    : path_(std::move(path)), problem_(std::move(problem)) {
  if (!std::filesystem::exists(path_)) return;
  const std::string expected = problem_;
  Load();
  if (problem_ != expected)
    throw InputError(path_, fmt::format("the run database is of another calibration problem "
                                        "(problem {} here, {} expected: another card, session "
                                        "or free parameters); use another --db",
                                        problem_, expected));
}

RunDatabase RunDatabase::Open(const std::string& path) {
  if (!std::filesystem::exists(path)) throw InputError(path, "no such run database");
  RunDatabase db;
  db.path_ = path;
  db.Load();
  return db;
}

void RunDatabase::Load() {
  H5E_auto2_t old_func;
  void* old_data;
  H5Eget_auto2(H5E_DEFAULT, &old_func, &old_data);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors become InputError, not HDF5 dumps
  struct Restore {
    H5E_auto2_t f;
    void* d;
    ~Restore() { H5Eset_auto2(H5E_DEFAULT, f, d); }
  } restore{old_func, old_data};
  if (H5Fis_hdf5(path_.c_str()) <= 0)
    throw InputError(path_, "not an HDF5 file (a run database is written by burdencal fit)");
  H5Id file(H5Fopen(path_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (file < 0) throw InputError(path_, "cannot open the run database");
  if (ReadStringAttr(file, "format").value_or("") != "burdencal.runs/1")
    throw InputError(path_, "attribute 'format' must be \"burdencal.runs/1\"");
  problem_ = ReadStringAttr(file, "problem").value_or("");
  if (H5Lexists(file, "runs", H5P_DEFAULT) <= 0) throw InputError(path_, "group /runs is missing");
  H5Id g(H5Gopen2(file, "runs", H5P_DEFAULT), H5Gclose);
  const auto key = ReadStrings(g, "key", path_), status = ReadStrings(g, "status", path_),
             reason = ReadStrings(g, "reason", path_), inputs = ReadStrings(g, "inputs", path_),
             obs = ReadStrings(g, "observables", path_),
             version = ReadStrings(g, "code_version", path_);
  const auto seed = ReadNumbers<int64_t>(g, "seed", H5T_NATIVE_INT64, path_);
  const auto wall = ReadNumbers<double>(g, "wall_s", H5T_NATIVE_DOUBLE, path_);
  const size_t n = key.size();
  if (status.size() != n || reason.size() != n || inputs.size() != n || obs.size() != n ||
      version.size() != n || seed.size() != n || wall.size() != n)
    throw InputError(path_, "the /runs datasets differ in length");
  runs_.clear();
  for (size_t i = 0; i < n; ++i) {
    RunRecord r;
    r.key = key[i], r.status = status[i], r.reason = reason[i], r.code_version = version[i];
    r.seed = seed[i], r.wall_s = wall[i];
    try {
      r.inputs = nlohmann::json::parse(inputs[i]);
      r.observables = obs[i].empty() ? nlohmann::json() : nlohmann::json::parse(obs[i]);
    } catch (const nlohmann::json::exception& e) {
      throw InputError(path_, fmt::format("/runs row {}: damaged JSON ({})", i, e.what()));
    }
    runs_.push_back(std::move(r));
  }
}

const RunRecord* RunDatabase::Find(const std::string& key) const {
  for (const auto& r : runs_)
    if (r.key == key) return &r;
  return nullptr;
}

void RunDatabase::Add(const RunRecord& run) {
  for (auto& r : runs_)
    if (r.key == run.key) {
      r = run;
      Save();
      return;
    }
  runs_.push_back(run);
  Save();
}

int RunDatabase::ForgetFailed() {
  const size_t before = runs_.size();
  runs_.erase(
      std::remove_if(runs_.begin(), runs_.end(), [](const RunRecord& r) { return !r.ok(); }),
      runs_.end());
  const int dropped = static_cast<int>(before - runs_.size());
  if (dropped > 0) Save();
  return dropped;
}

void RunDatabase::Save() const {
  const auto dir = std::filesystem::path(path_).parent_path();
  if (!dir.empty()) std::filesystem::create_directories(dir);
  const auto tmp = io::TempPathFor(path_);
  {
    H5Id file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    if (file < 0) throw InputError(path_, "cannot create the run database");
    WriteStringAttr(file, "format", "burdencal.runs/1");
    WriteStringAttr(file, "problem", problem_);
    H5Id g(H5Gcreate2(file, "runs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    std::vector<std::string> key, status, reason, inputs, obs, version;
    std::vector<int64_t> seed;
    std::vector<double> wall;
    for (const auto& r : runs_) {
      key.push_back(r.key), status.push_back(r.status), reason.push_back(r.reason);
      inputs.push_back(r.inputs.dump());
      obs.push_back(r.observables.is_null() ? "" : r.observables.dump());
      version.push_back(r.code_version), seed.push_back(r.seed), wall.push_back(r.wall_s);
    }
    WriteStrings(g, "key", key);
    WriteStrings(g, "status", status);
    WriteStrings(g, "reason", reason);
    WriteStrings(g, "inputs", inputs);
    WriteStrings(g, "observables", obs);
    WriteStrings(g, "code_version", version);
    WriteNumbers(g, "seed", seed, H5T_NATIVE_INT64);
    WriteNumbers(g, "wall_s", wall, H5T_NATIVE_DOUBLE);
    H5Fflush(file, H5F_SCOPE_GLOBAL);
  }
  io::CommitTemp(tmp, path_);
}

}  // namespace burdencal::calib
