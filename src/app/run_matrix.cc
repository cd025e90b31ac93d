#include "run_matrix.h"

#include <signal.h>

#include <regex>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "signals.h"

namespace fs = std::filesystem;

namespace nsl::app {

std::string Shard::Stem(const std::string& stem, bool summarize) const {
  return summarize || count == 1 ? stem : Str(stem, "_shard_", index, "_of_", count);
}

Shard ParseShard(const std::string& s) {
  static const std::regex re(R"(^(\d{1,6})/(\d{1,6})$)");
  std::smatch m;
  Require(std::regex_match(s, m, re), "--shard must be i/N (0 <= i < N), got '", s, "'");
  const int i = std::stoi(m[1]), n = std::stoi(m[2]);
  Require(n >= 1 && i < n, "--shard must be i/N with 0 <= i < N, got '", s, "'");
  return {i, n};
}

int MatrixResult::ExitCode() const {
  if (interrupted > 0 || signal != 0) return 128 + (signal != 0 ? signal : SIGINT);
  return failed > 0 ? 1 : 0;
}

nlohmann::json RunRow(const fs::path& dir, const std::string& error) {
  // Every row has every key, null where the run measured nothing.
  nlohmann::json row = nlohmann::json::object();
  for (const char* key :
       {"frames", "ate_se3_rmse", "ate_first_frame_rmse", "fscore", "lost_frames", "loops",
        "feedback_events", "feedback_keyframes", "seconds", "frames_per_second", "tracking_fps"})
    row[key] = nullptr;
  // A folder a run did not reach, or left unreadable, has no numbers: null, not an error.
  auto read = [](const fs::path& p) -> nlohmann::json {
    try {
      return ReadJsonFile(p.string());
    } catch (const Error&) {
      return nullptr;
    }
  };
  const nlohmann::json m = read(dir / "metrics.json"), t = read(dir / "timings.json");
  if (!error.empty()) {
    row["status"] = "error";
    row["error"] = error;
  } else if (!m.is_object()) {
    row["status"] = "missing";
  } else if (m.value("complete", false)) {
    row["status"] = "complete";
  } else {
    row["status"] = m.value("stopped", std::string("unfinished"));
    if (m.contains("error")) row["error"] = m["error"];
  }
  auto field = [](const nlohmann::json& j, std::initializer_list<const char*> path) {
    const nlohmann::json* v = &j;
    for (const char* key : path) {
      if (!v->is_object() || !v->contains(key)) return nlohmann::json();
      v = &(*v)[key];
    }
    return *v;
  };
  // A run that failed before it wrote its "running" record (a missing sequence, a bad --set)
  // leaves an earlier run's files: their numbers are not this run's.
  if (!error.empty()) return row;
  if (m.is_object()) {
    row["frames"] = m.value("frames", 0);
    row["ate_se3_rmse"] = field(m, {"ate_se3_rmse"});
    row["ate_first_frame_rmse"] = field(m, {"ate_first_frame_rmse"});
    row["fscore"] = field(m, {"reconstruction", "fscore"});
    row["lost_frames"] = field(m, {"tracking", "lost_frames"});
    row["loops"] = field(m, {"backend", "loops"});
    row["feedback_events"] = field(m, {"backend", "feedback_events"});
    row["feedback_keyframes"] = field(m, {"backend", "feedback_keyframes"});
  }
  if (t.is_object()) {
    const double total = t.value("total_s", 0.0);
    row["seconds"] = total;
    row["frames_per_second"] = total > 0 ? t.value("frames", 0) / total : 0.0;
    row["tracking_fps"] = field(t, {"tracking_fps"});
  }
  return row;
}

MatrixResult RunMatrix(Context& ctx, const std::vector<MatrixEntry>& entries,
                       const std::string& out, const MatrixOptions& options) {
  MatrixResult result;
  const StopOnSignals signals;
  const fs::path root(out);
  size_t taken = 0, done = 0;
  for (size_t k = 0; k < entries.size(); ++k) taken += options.shard.Takes(k) ? 1 : 0;
  for (size_t k = 0; k < entries.size(); ++k) {
    const MatrixEntry& e = entries[k];
    if (!options.summarize && !options.shard.Takes(k)) continue;
    const fs::path dir = root / e.folder;
    std::string error;
    if (!options.summarize && StopOnSignals::Signal() == 0) {
      log::Info(options.command, ": ", e.folder, " (", e.sequence, "), run ", ++done, " of ",
                taken);
      try {
        // A fresh config per entry: the entry's --set must not leak into the next one.
        Context one = ctx;
        one.config = AppConfig{};
        one.flags.sets.insert(one.flags.sets.end(), e.sets.begin(), e.sets.end());
        WithPrefix(e.where, [&] { one.ResolveConfig(); });
        RunRequest request{e.sequence, dir.string(), e.depth, StopOnSignals::Requested};
        RunAndWrite(one, request);
      } catch (const std::exception& ex) {
        error = ex.what();
        log::Err(options.command, ": ", e.folder, ": ", error);
      }
    }
    nlohmann::json row = RunRow(dir, error);
    row["entry"] = k;
    if (row["status"] == "error" || row["status"] == "missing") ++result.failed;
    if (row["status"] == "interrupted") ++result.interrupted;
    result.rows.push_back(std::move(row));
  }
  result.signal = StopOnSignals::Signal();
  return result;
}

std::string FormatNumber(const nlohmann::json& v, double scale, int digits) {
  if (!v.is_number()) return "-";
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << v.get<double>() * scale;
  return s.str();
}

}  // namespace nsl::app
