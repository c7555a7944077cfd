// `burdencal campaign`: see campaign_command.h.
//
// Protocol (tags): a worker sends kReady with an empty message; rank 0 answers kTask with a run's
// inputs (JSON) or kStop with nothing; the worker runs it and sends kResult with the record
// (JSON), which rank 0 stores at once (atomically). Only rank 0 touches the database.
#include "campaign_command.h"

#include <fmt/format.h>
#include <mpi.h>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>

#include "burdencal/calib/campaign.h"
#include "burdencal/imaging/session.h"
#include "burdencal/io/error.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace burdencal::cli {

namespace {
enum Tag { kReady = 1, kTask = 2, kStop = 3, kResult = 4 };

void SendText(const std::string& s, int to, int tag) {
  MPI_Send(s.data(), static_cast<int>(s.size()), MPI_CHAR, to, tag, MPI_COMM_WORLD);
}
std::string ReceiveText(int from, int tag, MPI_Status* status) {
  MPI_Probe(from, tag, MPI_COMM_WORLD, status);
  int n = 0;
  MPI_Get_count(status, MPI_CHAR, &n);
  std::string s(n, '\0');
  MPI_Recv(s.data(), n, MPI_CHAR, status->MPI_SOURCE, status->MPI_TAG, MPI_COMM_WORLD,
           MPI_STATUS_IGNORE);
  return s;
}
json RecordJson(const calib::RunRecord& r) {
  return {{"key", r.key},       {"status", r.status},           {"reason", r.reason},
          {"inputs", r.inputs}, {"observables", r.observables}, {"seed", r.seed},
          {"wall_s", r.wall_s}};
}
calib::RunRecord RecordFrom(const json& j) {
  calib::RunRecord r;
  r.key = j["key"], r.status = j["status"], r.reason = j["reason"], r.inputs = j["inputs"];
  r.observables = j["observables"], r.seed = j["seed"], r.wall_s = j["wall_s"];
  return r;
}
}  // namespace

CLI::App* AddCampaignCommand(CLI::App& app, CampaignArgs& a) {
  auto* cmd = app.add_subcommand(
      "campaign", "run a space-filling design of DEM heaps for a session (MPI task farm)");
  cmd->add_option("SESSION", a.session, "session folder with manifest.json")->required();
  cmd->add_option("--design", a.design, "number of design points")->required();
  cmd->add_option("--db", a.db, "run database (created or completed)")->required();
  cmd->add_option("--threads", a.threads, "OpenMP threads per DEM run")->capture_default_str();
  return cmd;
}

int RunCampaign(const CampaignArgs& a) {
  int initialised = 0;
  MPI_Initialized(&initialised);
  if (!initialised) MPI_Init(nullptr, nullptr);
  struct Finalise {
    ~Finalise() { MPI_Finalize(); }
  } finalise;
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const std::string scratch =
      (fs::temp_directory_path() / fmt::format("burdencal-campaign-{}-{}", ::getpid(), rank))
          .string();
  if (rank != 0) {
    // Worker: ask, run, return, until told to stop. An error on rank 0 aborts the job.
    while (true) {
      SendText("", 0, kReady);
      MPI_Status st;
      MPI_Probe(0, MPI_ANY_TAG, MPI_COMM_WORLD, &st);
      if (st.MPI_TAG == kStop) {
        MPI_Recv(nullptr, 0, MPI_CHAR, 0, kStop, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        break;
      }
      const json in = json::parse(ReceiveText(0, kTask, &st));
      SendText(RecordJson(calib::ExecuteRun(in, a.threads, scratch)).dump(), 0, kResult);
    }
    fs::remove_all(scratch);
    return 0;
  }
  int code = 0;
  try {
    if (a.design < 1 || a.design > 10000)
      throw InputError(a.session, "--design must be in [1, 10000]");
    if (a.threads < 1) throw InputError(a.session, "--threads must be >= 1");
    const json measured = imaging::RunSession(a.session);
    const calib::CalibrationProblem p = calib::LoadProblem(a.session, measured["card"]);
    if (p.free.empty()) throw InputError(p.manifest, "nothing is free: no campaign to run");
    if (p.kind_choice)
      throw InputError(p.manifest,
                       fmt::format("fit.free '{}': a campaign runs one kind's design; fix the "
                                   "kind in materials (or fit the kinds with burdencal fit)",
                                   p.kind_choice->name));
    calib::RunDatabase db(a.db, p.Fingerprint());
    std::vector<calib::CampaignTask> todo;
    const auto tasks = calib::CampaignDesign(p, a.design);
    for (const auto& t : tasks)
      if (!db.Find(t.key)) todo.push_back(t);
    std::cerr << fmt::format(
        "burdencal: campaign: {} runs in the design, {} already in {}, {} to run on {} "
        "process(es)\n",
        tasks.size(), tasks.size() - todo.size(), a.db, todo.size(), size);
    const auto t0 = std::chrono::steady_clock::now();
    size_t next = 0, done = 0;
    auto report = [&](const calib::RunRecord& r) {
      ++done;
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::cerr << fmt::format(
          "burdencal: campaign: run {}/{} {} seed {}: {} ({:.1f} s); {:.0f} "
          "s elapsed, ETA {:.0f} s\n",
          done, todo.size(), r.inputs["experiment"]["id"].get<std::string>(), r.seed,
          r.ok() ? fmt::format("angle {:.2f} deg", r.observables["angle_deg"].get<double>())
                 : "failed: " + r.reason,
          r.wall_s, el, el / done * (todo.size() - done));
    };
    if (size == 1) {
      for (const auto& t : todo) {
        const calib::RunRecord r = calib::ExecuteRun(t.inputs, a.threads, scratch);
        db.Add(r);
        report(r);
      }
    } else {
      int stopped = 0;
      while (stopped < size - 1) {
        MPI_Status st;
        MPI_Probe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &st);
        if (st.MPI_TAG == kResult) {
          const calib::RunRecord r =
              RecordFrom(json::parse(ReceiveText(st.MPI_SOURCE, kResult, &st)));
          db.Add(r);
          report(r);
          continue;
        }
        MPI_Recv(nullptr, 0, MPI_CHAR, st.MPI_SOURCE, kReady, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        if (next < todo.size()) {
          SendText(todo[next++].inputs.dump(), st.MPI_SOURCE, kTask);
        } else {
          MPI_Send(nullptr, 0, MPI_CHAR, st.MPI_SOURCE, kStop, MPI_COMM_WORLD);
          ++stopped;
        }
      }
    }
    fs::remove_all(scratch);
    size_t failed = 0;
    for (const auto& t : tasks)
      if (const auto* r = db.Find(t.key); !r || !r->ok()) ++failed;
    std::cout << fmt::format("campaign: {} design runs in {} ({} ran now, {} failed)\n",
                             tasks.size(), a.db, todo.size(), failed);
  } catch (const InputError& e) {
    std::cerr << "burdencal: " << e.what() << "\n";
    code = 2;
  } catch (const std::exception& e) {
    std::cerr << "burdencal: internal error: " << e.what() << "\n";
    code = 3;
  }
  if (code != 0 && size > 1) MPI_Abort(MPI_COMM_WORLD, code);  // workers wait on rank 0
  return code;
}

}  // namespace burdencal::cli
