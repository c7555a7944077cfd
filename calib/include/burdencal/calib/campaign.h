// A campaign: a space-filling design of DEM heaps run ahead of a fit, on as many processes as
// there are (issue #11: `mpirun -np N burdencal campaign SESSION --design M --db DB`). The task
// list and the execution of one run live here; the MPI task farm that hands them out is the
// CLI's (rank 0 owns the database). A task whose key is already in the database is done, so a
// campaign stopped for any reason is completed by running it again (a run lost in flight is
// handed out again), and `fit` uses every campaign run of its problem beside its own.
#pragma once

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "burdencal/calib/problem.h"
#include "burdencal/calib/run_database.h"

namespace burdencal::calib {

struct CampaignTask {
  std::string heap_id;
  nlohmann::json inputs;  // HeapRunInputs + "origin": "campaign"
  std::string key;
};

// `points` maximin Latin-hypercube points (seed 2) over the free parameters, one run per fitted
// heap condition at each, with seeds 10000 + i.
std::vector<CampaignTask> CampaignDesign(const CalibrationProblem& p, int points);

// Runs the DEM heap of `inputs` and returns its record: ok with the observables, or failed with
// the reason (a heap that never came to rest, a view that cannot be read) — never NaN data.
RunRecord ExecuteRun(const nlohmann::json& inputs, int threads, const std::string& scratch_dir);

}  // namespace burdencal::calib
