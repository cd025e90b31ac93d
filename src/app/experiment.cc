#include "experiment.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <regex>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/synth/presets.h"

namespace fs = std::filesystem;

namespace nsl::app {

void ExperimentOptions::Validate() const {
  Require(!presets.empty() || !sequences.empty(), "--presets / --sequence: no sequence to run");
  for (const std::string& p : presets) {
    const auto& known = synth::PresetNames();
    if (std::find(known.begin(), known.end(), p) == known.end()) {
      std::string names;
      for (const auto& n : known) names += (names.empty() ? "" : ", ") + n;
      Fail("--presets: unknown preset '", p, "' (", names, ", or all)");
    }
  }
  Require(frames >= 2 && frames <= 1000000, "--frames must be in [2, 1000000], got ", frames);
  Require(width >= 16 && height >= 16 && width <= 8192 && height <= 8192,
          "--size must be within 16x16 and 8192x8192, got ", width, "x", height);
  Require(!depth.empty(), "--depth must name a depth source");
  Require(!out.empty(), "--out must name a folder");
}

ExperimentFlags::ExperimentFlags() {
  const ExperimentOptions d;
  tier = ToName(d.tier);
  size = Str(d.width, "x", d.height);
  depth = d.depth;
  target = ToName(d.target);
  shard = d.shard.Name();
  frames = d.frames;
}

void ExperimentFlags::AddTo(CLI::App* cmd) {
  cmd->add_option("--presets", presets,
                  "synthetic presets, comma-separated, or all (default: all, unless --sequence "
                  "is given)");
  cmd->add_option("--sequence", sequences,
                  "a sequence folder to run as it is (repeatable; e.g. real data with --depth "
                  "sensor)");
  cmd->add_option("--tier", tier, ChoicesOf<synth::Realism>() + ": the presets' realism")
      ->capture_default_str();
  cmd->add_option("--frames", frames, "frames each preset is synthesised with")
      ->capture_default_str();
  cmd->add_option("--size", size, "the presets' image size WIDTHxHEIGHT")->capture_default_str();
  cmd->add_option("--depth", depth, "depth source of every run: gt | sensor | sgm | neural")
      ->capture_default_str();
  cmd->add_option("--target", target,
                  ChoicesOf<MapTarget>() +
                      ": what tracking aligns against (gaussian: the optimised Gaussian map, as "
                      "the paper; depth: the depth keyframes)")
      ->capture_default_str();
  cmd->add_option("--out", out,
                  "output folder: sequences/<tier>/<preset>, runs/<sequence>/<run>, the tables")
      ->required();
  cmd->add_option("--shard", shard,
                  "i/N: only the runs k with k mod N = i (0-based), for array jobs")
      ->capture_default_str();
  cmd->add_flag("--summarize", summarize, "run nothing: gather every run's folder into the tables");
}

ExperimentOptions ExperimentFlags::ToOptions() const {
  ExperimentOptions o;
  if (presets == "all" || (presets.empty() && sequences.empty())) {
    o.presets = synth::PresetNames();
  } else if (!presets.empty()) {
    std::stringstream list(presets);
    for (std::string p; std::getline(list, p, ',');) {
      Require(!p.empty(), "--presets: an empty name in '", presets, "'");
      Require(std::find(o.presets.begin(), o.presets.end(), p) == o.presets.end(), "--presets: '",
              p, "' is named twice");
      o.presets.push_back(p);
    }
  }
  o.sequences = sequences;
  o.tier = ParseNameOrFail<synth::Realism>(tier, "--tier");
  o.frames = frames;
  ParseSize(size, "--size", &o.width, &o.height);
  o.depth = depth;
  o.target = ParseNameOrFail<MapTarget>(target, "--target");
  o.out = out;
  o.shard = ParseShard(shard);
  o.summarize = summarize;
  o.Validate();
  return o;
}

namespace {

fs::path PresetFolder(const ExperimentOptions& o, const std::string& preset) {
  return fs::path(o.out) / "sequences" / ToName(o.tier) / preset;
}

// Whether `dir` holds the preset as requested: a sequence that opens (every frame file there,
// sequence.yaml written last) with the frame count and size asked for. The seed and the synth
// options are not recorded in it: remove the folder to synthesise it anew with others.
bool HoldsSequence(const Context& ctx, const fs::path& dir, const ExperimentOptions& o) {
  if (!fs::is_regular_file(dir / "sequence.yaml")) return false;
  try {
    const io::Sequence seq = io::OpenSequence(dir.string(), ctx.config.sequence);
    return seq.size() == o.frames && seq.rig.rgb.width == o.width && seq.rig.rgb.height == o.height;
  } catch (const Error& e) {
    log::Warn(dir.string(), ": not a complete sequence (", e.what(), "); synthesising it again");
    return false;
  }
}

synth::SynthOptions PresetSynthOptions(const Context& ctx, const ExperimentOptions& o,
                                       const std::string& preset) {
  synth::SynthOptions s = ctx.config.synth;
  s.sl = ctx.config.synth_sl;
  s.preset = preset;
  s.seed = 0;  // synth's default: the presets as `nslslam synth --preset P` writes them
  s.frames = o.frames;
  s.width = o.width;
  s.height = o.height;
  s.realism = o.tier;
  s.Validate();
  return s;
}

}  // namespace

std::vector<ExperimentSequence> ExperimentSequences(const ExperimentOptions& o) {
  std::vector<ExperimentSequence> out;
  std::map<std::string, std::string> paths;  // name -> path, to refuse two with one folder
  static const std::regex kName("[A-Za-z0-9._-]+");
  auto add = [&](ExperimentSequence s) {
    Require(std::regex_match(s.name, kName) && s.name != "." && s.name != "..", "--sequence ",
            s.path, ": its folder name '", s.name,
            "' must be letters, digits, '.', '_' or '-' (it names the result folder)");
    const auto [it, fresh] = paths.emplace(s.name, s.path);
    Require(fresh, "--sequence ", s.path, ": its result folder '", s.name, "' is also ", it->second,
            "'s");
    out.push_back(std::move(s));
  };
  for (const std::string& p : o.presets) add({p, PresetFolder(o, p).string(), true});
  for (const std::string& path : o.sequences) {
    const fs::path p = fs::path(path).lexically_normal();
    const std::string name =
        (p.has_filename() ? p.filename() : p.parent_path().filename()).string();
    add({name, path, false});
  }
  return out;
}

void RequireDepthSource(const Context& ctx, const std::string& depth) {
  try {
    DepthSources(ctx.config).RequireAvailable(depth);
  } catch (const Error& e) {
    Fail("--depth: ", e.what());
  }
}

void PrepareSequences(Context& ctx, const ExperimentOptions& o,
                      const std::vector<ExperimentSequence>& sequences,
                      const std::vector<bool>& needed) {
  for (size_t k = 0; k < sequences.size(); ++k) {
    const ExperimentSequence& s = sequences[k];
    if (!s.preset || !needed[k]) continue;
    const fs::path dir(s.path);
    if (HoldsSequence(ctx, dir, o)) {
      log::Info("synth: reusing ", s.path);
      continue;
    }
    const synth::SynthOptions so = PresetSynthOptions(ctx, o, s.name);
    CreateOutputDirectory(dir.parent_path().string());
    const bool fresh = !fs::exists(dir);
    // An earlier sequence of other frames or size is rewritten in place (the sequence writer
    // replaces only a sequence's own files); a new one goes under a temporary name first.
    const fs::path target = fresh ? dir.parent_path() / Str(".", s.name, ".tmp-", getpid()) : dir;
    log::Info("synth: ", so.frames, " frames of ", s.name, " at ", so.width, "x", so.height, " (",
              ToName(so.realism), ") into ", s.path);
    ThreadPool pool(ctx.config.threads);
    std::error_code ec;
    try {
      synth::Synthesize(so, target.string(), pool, ProgressLogger("synth " + s.name));
    } catch (const std::exception&) {
      if (fresh) fs::remove_all(target, ec);  // ours alone; a rewritten one lacks sequence.yaml
      throw;
    }
    if (!fresh) continue;
    fs::rename(target, dir, ec);
    if (ec) {
      // Another shard renamed its copy into place first: keep that one.
      fs::remove_all(target, ec);
      Require(HoldsSequence(ctx, dir, o), s.path,
              ": cannot move the synthesised sequence into "
              "place");
    }
  }
}

std::string TargetSet(MapTarget target) {
  return Str("mapping.enabled=", target == MapTarget::kGaussian ? "true" : "false");
}

MatrixResult RunExperiment(Context& ctx, const ExperimentOptions& o, const std::string& command,
                           const std::vector<ExperimentSequence>& sequences,
                           const std::vector<ExperimentRun>& runs) {
  std::vector<MatrixEntry> entries;
  for (const ExperimentRun& r : runs) {
    MatrixEntry m;
    m.folder = r.folder;
    m.sequence = sequences[r.sequence].path;
    m.depth = o.depth;
    m.sets.push_back(TargetSet(o.target));
    m.sets.insert(m.sets.end(), r.sets.begin(), r.sets.end());
    entries.push_back(std::move(m));
  }
  if (!o.summarize) RequireDepthSource(ctx, o.depth);
  CreateOutputDirectory(o.out);
  if (!o.summarize) {
    std::vector<bool> needed(sequences.size(), false);
    for (size_t k = 0; k < runs.size(); ++k)
      if (o.shard.Takes(k)) needed[runs[k].sequence] = true;
    PrepareSequences(ctx, o, sequences, needed);
  }
  MatrixOptions mo;
  mo.shard = o.shard;
  mo.summarize = o.summarize;
  mo.command = command;
  MatrixResult result = RunMatrix(ctx, entries, o.out, mo);
  for (auto& row : result.rows) {
    const size_t k = row["entry"].get<size_t>();
    row["sequence"] = sequences[runs[k].sequence].name;
    row["folder"] = entries[k].folder;
    row["sets"] = entries[k].sets;
  }
  return result;
}

namespace {

// The sum and count of rows[*][key] over the complete rows that have the number.
std::pair<double, int> SumAndCount(const std::vector<const nlohmann::json*>& rows,
                                   const char* key) {
  double sum = 0;
  int n = 0;
  for (const nlohmann::json* r : rows) {
    if (r->value("status", std::string()) != "complete") continue;
    const auto it = r->find(key);
    if (it == r->end() || !it->is_number()) continue;
    sum += it->get<double>();
    ++n;
  }
  return {sum, n};
}

}  // namespace

nlohmann::json MeanOf(const std::vector<const nlohmann::json*>& rows, const char* key, int* count) {
  const auto [sum, n] = SumAndCount(rows, key);
  if (count) *count = n;
  return n > 0 ? nlohmann::json(sum / n) : nlohmann::json();
}

nlohmann::json SumOf(const std::vector<const nlohmann::json*>& rows, const char* key) {
  const auto [sum, n] = SumAndCount(rows, key);
  return n > 0 ? nlohmann::json(sum) : nlohmann::json();
}

nlohmann::json ExperimentHeader(const std::string& command, const Context& ctx,
                                const ExperimentOptions& o,
                                const std::vector<ExperimentSequence>& sequences) {
  nlohmann::json seqs = nlohmann::json::array();
  for (const auto& s : sequences)
    seqs.push_back({{"name", s.name}, {"path", s.path}, {"preset", s.preset}});
  return {{"command", command},
          {"tier", ToName(o.tier)},
          {"frames", o.frames},
          {"size", Str(o.width, "x", o.height)},
          {"seed", 0},
          {"depth", o.depth},
          {"target", ToName(o.target)},
          {"threads", ctx.config.threads.num_threads},
          {"config", ctx.flags.config_file},
          {"sets", ctx.flags.sets},
          {"shard", o.summarize ? "all" : o.shard.Name()},
          {"sequences", seqs}};
}

std::string ExperimentSettingsLine(const Context& ctx, const ExperimentOptions& o,
                                   const std::vector<ExperimentSequence>& sequences) {
  int presets = 0;
  for (const auto& s : sequences) presets += s.preset ? 1 : 0;
  std::ostringstream md;
  auto plural = [](size_t n, const char* what) { return Str(n, " ", what, n == 1 ? "" : "s"); };
  md << plural(sequences.size(), "sequence") << " (";
  if (presets > 0)
    md << plural(static_cast<size_t>(presets), "preset") << ", " << ToName(o.tier) << " tier, "
       << o.frames << " frames at " << o.width << "x" << o.height << ", seed 0";
  if (presets > 0 && presets < static_cast<int>(sequences.size())) md << "; ";
  if (presets < static_cast<int>(sequences.size()))
    md << sequences.size() - static_cast<size_t>(presets) << " given by path";
  md << "), depth `" << o.depth << "`, target `" << ToName(o.target) << "` (" << TargetSet(o.target)
     << ")";
  if (!ctx.flags.config_file.empty()) md << ", `--config " << ctx.flags.config_file << "`";
  for (const auto& s : ctx.flags.sets) md << ", `--set " << s << "`";
  md << ".";
  return md.str();
}

std::string RunsMarkdown(const nlohmann::json& rows, const std::string& label_header,
                         const std::function<std::string(const nlohmann::json&)>& label) {
  auto num = [](const nlohmann::json& r, const char* key, double scale, int digits) {
    return FormatNumber(r.value(key, nlohmann::json()), scale, digits);
  };
  std::ostringstream md;
  md << "| sequence | " << label_header
     << " | status | ATE first-frame (m) | ATE se3 (m) | F-score (%) | LOST | loops | feedback "
        "events | tracking frames/s | seconds |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows)
    md << "| " << r.value("sequence", std::string()) << " | " << label(r) << " | "
       << r.value("status", std::string()) << " | " << num(r, "ate_first_frame_rmse", 1, 4) << " | "
       << num(r, "ate_se3_rmse", 1, 4) << " | " << num(r, "fscore", 100, 1) << " | "
       << num(r, "lost_frames", 1, 0) << " | " << num(r, "loops", 1, 0) << " | "
       << num(r, "feedback_events", 1, 0) << " | " << num(r, "tracking_fps", 1, 1) << " | "
       << num(r, "seconds", 1, 1) << " |\n";
  bool first = true;
  for (const auto& r : rows) {
    if (!r.contains("error")) continue;
    if (first) md << "\nFailed runs:\n\n";
    first = false;
    md << "- " << r.value("sequence", std::string()) << ", " << label(r) << ": "
       << r["error"].get<std::string>() << "\n";
  }
  return md.str();
}

}  // namespace nsl::app
