// nslslam batch: `run` over the sequences of a manifest, one result folder each and a summary
// table; --shard i/N takes every N-th entry so that array jobs of an existing scheduler (Slurm,
// GNU parallel) share a large evaluation, and --summarize gathers their folders afterwards.

#include <signal.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#include "app.h"
#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/io/atomic_file.h"
#include "signals.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

// One manifest line: SEQUENCE [--name NAME] [--depth SOURCE] [--set key=value]...
struct BatchEntry {
  int line = 0;
  std::string sequence, name, depth;
  std::vector<std::string> sets;
};

std::vector<BatchEntry> ReadManifest(const std::string& path) {
  std::ifstream in(path);
  Require(in.good(), path, ": cannot read the manifest");
  const fs::path base = fs::path(path).parent_path();
  std::vector<BatchEntry> entries;
  std::map<std::string, int> names;  // name -> line, to refuse two entries writing one folder
  int number = 0;
  for (std::string line; std::getline(in, line);) {
    ++number;
    std::istringstream words(line.substr(0, line.find('#')));
    std::vector<std::string> w;
    for (std::string s; words >> s;) w.push_back(s);
    if (w.empty()) continue;
    BatchEntry e;
    e.line = number;
    const fs::path seq(w[0]);
    e.sequence = (seq.is_absolute() ? seq : base / seq).lexically_normal().string();
    for (size_t k = 1; k < w.size(); k += 2) {
      Require(k + 1 < w.size(), path, ":", number, ": '", w[k], "' needs a value");
      if (w[k] == "--name")
        e.name = w[k + 1];
      else if (w[k] == "--depth")
        e.depth = w[k + 1];
      else if (w[k] == "--set")
        e.sets.push_back(w[k + 1]);
      else
        Fail(path, ":", number, ": unknown option '", w[k], "' (--name, --depth, --set)");
    }
    if (e.name.empty()) e.name = fs::path(e.sequence).filename().string();
    static const std::regex kName("[A-Za-z0-9._-]+");
    Require(std::regex_match(e.name, kName) && e.name != "." && e.name != "..", path, ":", number,
            ": the result folder name '", e.name, "' must be letters, digits, '.', '_' or '-'");
    const auto [it, fresh] = names.emplace(e.name, number);
    Require(fresh, path, ":", number, ": the result folder '", e.name, "' is also line ",
            it->second, "'s; give one of them --name");
    entries.push_back(std::move(e));
  }
  Require(!entries.empty(), path, ": the manifest names no sequence");
  return entries;
}

// "i/N" with 0 <= i < N.
std::pair<int, int> ParseShard(const std::string& s) {
  static const std::regex re(R"(^(\d{1,6})/(\d{1,6})$)");
  std::smatch m;
  Require(std::regex_match(s, m, re), "--shard must be i/N (0 <= i < N), got '", s, "'");
  const int i = std::stoi(m[1]), n = std::stoi(m[2]);
  Require(n >= 1 && i < n, "--shard must be i/N with 0 <= i < N, got '", s, "'");
  return {i, n};
}

// A summary row from a result folder: what its metrics.json and timings.json say.
nlohmann::json RowOf(const BatchEntry& e, const fs::path& dir, const std::string& error) {
  nlohmann::json row = {{"name", e.name}, {"sequence", e.sequence}};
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
  } else if (m.is_null()) {
    row["status"] = "missing";
  } else if (m.value("complete", false)) {
    row["status"] = "complete";
  } else {
    row["status"] = m.value("stopped", std::string("unfinished"));
  }
  if (m.is_object()) {
    row["frames"] = m.value("frames", 0);
    row["ate_se3_rmse"] = m.contains("ate_se3_rmse") ? m["ate_se3_rmse"] : nlohmann::json();
    row["ate_first_frame_rmse"] =
        m.contains("ate_first_frame_rmse") ? m["ate_first_frame_rmse"] : nlohmann::json();
    if (m.contains("tracking") && m["tracking"].is_object())
      row["lost_frames"] = m["tracking"].value("lost_frames", 0);
  }
  if (t.is_object()) {
    row["seconds"] = t.value("total_s", 0.0);
    row["frames_per_second"] =
        t.value("total_s", 0.0) > 0 ? t.value("frames", 0) / t.value("total_s", 0.0) : 0.0;
  }
  return row;
}

std::string MarkdownOf(const nlohmann::json& rows) {
  auto num = [](const nlohmann::json& v, double scale, int digits) {
    if (!v.is_number()) return std::string("-");
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(digits);
    s << v.get<double>() * scale;
    return s.str();
  };
  std::ostringstream md;
  md << "| sequence | status | frames | LOST | ATE se3 (cm) | ATE first-frame (cm) | seconds | "
        "frames/s |\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows)
    md << "| " << r["name"].get<std::string>() << " | " << r["status"].get<std::string>() << " | "
       << num(r.value("frames", nlohmann::json()), 1, 0) << " | "
       << num(r.value("lost_frames", nlohmann::json()), 1, 0) << " | "
       << num(r.value("ate_se3_rmse", nlohmann::json()), 100, 2) << " | "
       << num(r.value("ate_first_frame_rmse", nlohmann::json()), 100, 2) << " | "
       << num(r.value("seconds", nlohmann::json()), 1, 1) << " | "
       << num(r.value("frames_per_second", nlohmann::json()), 1, 1) << " |\n";
  return md.str();
}

struct BatchArgs {
  std::string manifest, out, shard = "0/1";
  bool summarize = false;
};

}  // namespace

void AddBatchCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "batch",
      "run every sequence of a manifest (lines: SEQUENCE [--name N] [--depth D] [--set k=v]...), "
      "one result folder each, and a summary table");
  auto a = std::make_shared<BatchArgs>();
  cmd->add_option("manifest", a->manifest, "manifest file")->required();
  cmd->add_option("--out", a->out, "output folder: OUT/<name>/ per sequence, summary files")
      ->required();
  cmd->add_option("--shard", a->shard,
                  "i/N: only the entries k with k mod N = i (0-based), for array jobs")
      ->capture_default_str();
  cmd->add_flag("--summarize", a->summarize,
                "run nothing: gather every entry's folder into summary.json / summary.md");
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    const auto [shard, shards] = ParseShard(a->shard);
    const std::vector<BatchEntry> entries = ReadManifest(a->manifest);
    CreateOutputDirectory(a->out);
    const fs::path out(a->out);
    nlohmann::json rows = nlohmann::json::array();
    int failed = 0, interrupted = 0;
    const StopOnSignals signals;
    for (size_t k = 0; k < entries.size(); ++k) {
      const BatchEntry& e = entries[k];
      if (!a->summarize && static_cast<int>(k % static_cast<size_t>(shards)) != shard) continue;
      const fs::path dir = out / e.name;
      std::string error;
      if (!a->summarize && StopOnSignals::Signal() == 0) {
        log::Info("batch: ", e.name, " (", e.sequence, ")");
        const Stopwatch t;
        try {
          Context one = ctx;
          one.config = AppConfig{};
          one.flags.sets.insert(one.flags.sets.end(), e.sets.begin(), e.sets.end());
          WithPrefix(Str(a->manifest, ":", e.line), [&] { one.ResolveConfig(); });
          RunRequest request{e.sequence, dir.string(), e.depth, StopOnSignals::Requested};
          RunAndWrite(one, request);
        } catch (const std::exception& ex) {
          error = ex.what();
          log::Err("batch: ", e.name, ": ", error);
        }
      }
      nlohmann::json row = RowOf(e, dir, error);
      if (row["status"] == "error" || row["status"] == "missing") ++failed;
      if (row["status"] == "interrupted") ++interrupted;
      rows.push_back(std::move(row));
    }
    const std::string stem =
        a->summarize || shards == 1 ? "summary" : Str("summary_shard_", shard, "_of_", shards);
    const nlohmann::json summary = {{"command", "batch"},
                                    {"manifest", a->manifest},
                                    {"shard", a->summarize ? "all" : a->shard},
                                    {"sequences", rows.size()},
                                    {"failed", failed},
                                    {"interrupted", interrupted},
                                    {"rows", rows}};
    WriteJsonFile((out / (stem + ".json")).string(), summary);
    io::WriteFileAtomically((out / (stem + ".md")).string(), MarkdownOf(rows));
    PrintJson({{"command", "batch"},
               {"sequences", rows.size()},
               {"failed", failed},
               {"interrupted", interrupted},
               {"summary", (out / (stem + ".json")).string()}});
    if (interrupted > 0 || StopOnSignals::Signal() != 0)
      ctx.exit_code = 128 + (StopOnSignals::Signal() != 0 ? StopOnSignals::Signal() : SIGINT);
    else if (failed > 0)
      ctx.exit_code = 1;
  });
}

}  // namespace nsl::app
