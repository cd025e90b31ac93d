// nslslam batch: `run` over the sequences of a manifest, one result folder each and a summary
// table; --shard i/N takes every N-th entry so that array jobs of an existing scheduler (Slurm,
// GNU parallel) share a large evaluation, and --summarize gathers their folders afterwards.

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#include "app.h"
#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/io/atomic_file.h"
#include "run_matrix.h"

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

std::string MarkdownOf(const nlohmann::json& rows) {
  auto num = [](const nlohmann::json& r, const char* key, double scale, int digits) {
    return FormatNumber(r.value(key, nlohmann::json()), scale, digits);
  };
  std::ostringstream md;
  md << "| sequence | status | frames | LOST | ATE se3 (cm) | ATE first-frame (cm) | seconds | "
        "frames/s |\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows)
    md << "| " << r["name"].get<std::string>() << " | " << r["status"].get<std::string>() << " | "
       << num(r, "frames", 1, 0) << " | " << num(r, "lost_frames", 1, 0) << " | "
       << num(r, "ate_se3_rmse", 100, 2) << " | " << num(r, "ate_first_frame_rmse", 100, 2) << " | "
       << num(r, "seconds", 1, 1) << " | " << num(r, "frames_per_second", 1, 1) << " |\n";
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
    MatrixOptions options;
    options.shard = ParseShard(a->shard);
    options.summarize = a->summarize;
    options.command = "batch";
    const std::vector<BatchEntry> entries = ReadManifest(a->manifest);
    std::vector<MatrixEntry> matrix;
    for (const BatchEntry& e : entries)
      matrix.push_back({e.name, e.sequence, e.depth, e.sets, Str(a->manifest, ":", e.line)});
    CreateOutputDirectory(a->out);
    const fs::path out(a->out);
    MatrixResult result = RunMatrix(ctx, matrix, a->out, options);
    for (auto& row : result.rows) {
      const BatchEntry& e = entries[row["entry"].get<size_t>()];
      row["name"] = e.name;
      row["sequence"] = e.sequence;
      row.erase("entry");
    }
    const std::string stem = options.shard.Stem("summary", a->summarize);
    const nlohmann::json summary = {{"command", "batch"},
                                    {"manifest", a->manifest},
                                    {"shard", a->summarize ? "all" : a->shard},
                                    {"sequences", result.rows.size()},
                                    {"failed", result.failed},
                                    {"interrupted", result.interrupted},
                                    {"rows", result.rows}};
    WriteJsonFile((out / (stem + ".json")).string(), summary);
    io::WriteFileAtomically((out / (stem + ".md")).string(), MarkdownOf(result.rows));
    PrintJson({{"command", "batch"},
               {"sequences", result.rows.size()},
               {"failed", result.failed},
               {"interrupted", result.interrupted},
               {"summary", (out / (stem + ".json")).string()}});
    ctx.exit_code = result.ExitCode();
  });
}

}  // namespace nsl::app
