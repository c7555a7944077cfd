// Campaign design and the execution of one run: see campaign.h.
#include "burdencal/calib/campaign.h"

#include <chrono>
#include <filesystem>

#include "burdencal/calib/design.h"
#include "burdencal/io/error.h"

namespace burdencal::calib {

std::vector<CampaignTask> CampaignDesign(const CalibrationProblem& p, int points) {
  std::vector<CampaignTask> tasks;
  const Eigen::MatrixXd X = LatinHypercube(points, static_cast<int>(p.free.size()), 2);
  for (int i = 0; i < points; ++i)
    for (const auto& h : p.heaps) {
      if (!h.fitted) continue;
      CampaignTask t;
      t.heap_id = h.id;
      t.inputs = HeapRunInputs(p, h, p.Values(X.row(i).transpose()), 10000 + i);
      t.inputs["origin"] = "campaign";
      t.key = RunKey(t.inputs, kHeapDemVersion);
      tasks.push_back(std::move(t));
    }
  return tasks;
}

RunRecord ExecuteRun(const nlohmann::json& inputs, int threads, const std::string& scratch) {
  RunRecord rec;
  rec.inputs = inputs;
  rec.key = RunKey(inputs, kHeapDemVersion);
  rec.seed = inputs.value("seed", int64_t{0});
  const auto t0 = std::chrono::steady_clock::now();
  const std::string dir = (std::filesystem::path(scratch) / ("run-" + rec.key)).string();
  try {
    rec.observables = SimulateHeapRun(inputs, threads, dir);
  } catch (const InputError& e) {
    rec.status = "failed", rec.reason = e.what();
  }
  std::filesystem::remove_all(dir);
  rec.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rec;
}

}  // namespace burdencal::calib
