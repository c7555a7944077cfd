// `burdencal campaign`: a space-filling design of DEM heaps for a session, run as an MPI task
// farm (rank 0 owns the run database and hands out runs; the same binary runs alone without
// mpirun). See calib/campaign.h and docs/cli.md.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace burdencal::cli {

struct CampaignArgs {
  std::string session, db;
  int design = 0, threads = 1;
};
CLI::App* AddCampaignCommand(CLI::App& app, CampaignArgs& a);
// Called on every rank; returns the exit code.
int RunCampaign(const CampaignArgs& a);

}  // namespace burdencal::cli
