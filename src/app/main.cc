// nslslam: structured-light SLAM command-line tool. See README.md and docs/.

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <regex>
#include <variant>

#include "app.h"
#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/io/atomic_file.h"

namespace nsl::app {

std::vector<config::Section> AppConfig::Sections() {
  return {config::MakeSection("threads", threads),
          config::MakeSection("sequence", sequence),
          config::MakeSection("eval.ate", ate),
          config::MakeSection("eval.rpe", rpe),
          config::MakeSection("eval.depth", depth_eval),
          config::MakeSection("eval.recon", recon),
          config::MakeSection("eval.reference_gap", reference_gap),
          config::MakeSection("eval.consistency", consistency),
          config::MakeSection("synth", synth),
          config::MakeSection("synth.sl", synth_sl),
          config::MakeSection("synth.handheld", synth.handheld),
          config::MakeSection("depth", depth),
          config::MakeSection("depth.sgm", depth.sgm),
          config::MakeSection("depth.neural", depth.neural),
          config::MakeSection("pipeline", pipeline),
          config::MakeSection("mapping", mapping),
          config::MakeSection("mapping", map),
          config::MakeSection("mapping.lr", map.lr),
          config::MakeSection("mapping.feedback_lr", map.feedback_lr),
          config::MakeSection("mapping.mapper", mapper),
          config::MakeSection("recon", fusion),
          config::MakeSection("tracking", tracker.tracking),
          config::MakeSection("tracking.source", tracker.source),
          config::MakeSection("tracking.map", tracker.map),
          config::MakeSection("tracking.gicp", tracker.gicp),
          config::MakeSection("tracking.anchor", tracker.anchor),
          config::MakeSection("tracking.keyframes", tracker.keyframes),
          config::MakeSection("tracking.relocalize", tracker.relocalize),
          config::MakeSection("backend", backend),
          config::MakeSection("report", report)};
}

void InstallLogger(const std::string& level_name);

void Context::Prepare() {
  InstallLogger(flags.log_level);
  ResolveConfig();
}

void Context::ResolveConfig() {
  auto sections = config.Sections();
  if (!flags.config_file.empty()) config::LoadYamlFile(flags.config_file, sections);
  for (const auto& s : flags.sets) config::ApplyOverride(s, sections);
  if (flags.threads >= 0) config.threads.num_threads = flags.threads;
  config::ValidateAll(sections);
  for (const ConfigFlag& f : flags.config_flags) {
    config::SetField(f.key, f.value, f.flag, sections);
    try {
      config::ValidateAll(sections);  // valid before this flag: a failure is the flag's
    } catch (const Error& e) {
      Fail(f.flag, ": ", e.what());
    }
  }
}

CLI::Option* AddConfigFlag(CLI::App* cmd, Context& ctx, const std::string& flag,
                           const std::string& key, const std::string& help) {
  const std::vector<config::Section> sections = ctx.config.Sections();
  const config::Field* field = config::FindField(sections, key);
  Require(field != nullptr, flag, ": no config field '", key, "'");
  const char* type = std::holds_alternative<int*>(field->ref)      ? "INT"
                     : std::holds_alternative<double*>(field->ref) ? "FLOAT"
                                                                   : "TEXT";
  return cmd
      ->add_option_function<std::string>(
          flag,
          [&ctx, flag, key](const std::string& value) {
            ctx.flags.config_flags.push_back({flag, key, value});
          },
          help)
      ->type_name(type);
}

CLI::Validator FiniteNumber(const std::string& what, std::function<bool(double)> ok) {
  return CLI::Validator(
      [what, ok](std::string& text) -> std::string {
        char* end = nullptr;
        errno = 0;
        const double v = std::strtod(text.c_str(), &end);
        if (text.empty() || *end != '\0' || errno != 0 || !std::isfinite(v) || !ok(v))
          return "must be " + what + ", got '" + text + "'";
        return std::string();
      },
      what);
}

namespace {

// JSON numbers: non-finite values become null rather than invalid JSON.
nlohmann::json Sanitize(const nlohmann::json& j) {
  if (j.is_number_float() && !std::isfinite(j.get<double>())) return nullptr;
  if (j.is_object()) {
    nlohmann::json o = nlohmann::json::object();
    for (auto it = j.begin(); it != j.end(); ++it) o[it.key()] = Sanitize(it.value());
    return o;
  }
  if (j.is_array()) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& v : j) a.push_back(Sanitize(v));
    return a;
  }
  return j;
}

}  // namespace

void PrintJson(const nlohmann::json& j) {
  std::cout << Sanitize(j).dump(2) << std::endl;
  Require(static_cast<bool>(std::cout), "stdout: the JSON result could not be written");
}

void CreateOutputDirectory(const std::string& path) {
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  Require(!ec && std::filesystem::is_directory(path), path, ": cannot create output directory (",
          ec ? ec.message() : "not a directory", ")");
}

void WriteJsonFile(const std::string& path, const nlohmann::json& j) {
  io::WriteFileAtomically(path, Sanitize(j).dump(2) + "\n");
}

nlohmann::json ReadJsonFile(const std::string& path) {
  std::ifstream in(path);
  Require(in.good(), path, ": cannot be read");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    Fail(path, ": not valid JSON (", e.what(), ")");
  }
}

void RemovePreviousOutputs(const std::string& dir,
                           const std::function<bool(const std::string&)>& owned) {
  const int removed = io::RemoveOutputs(dir, owned);
  if (removed > 0) log::Info(dir, ": removed ", removed, " files of an earlier run");
}

void ParseSize(const std::string& text, const std::string& flag, int* width, int* height) {
  static const std::regex re("^([0-9]{1,5})x([0-9]{1,5})$");
  std::smatch m;
  Require(std::regex_match(text, m, re), flag, " must be WIDTHxHEIGHT (e.g. 848x480), got '", text,
          "'");
  *width = std::stoi(m[1]);
  *height = std::stoi(m[2]);
}

bool IsFrameFileName(const std::string& name) {
  const size_t digits = name.size() - std::min<size_t>(name.size(), 4);
  return digits >= 6 && name.compare(digits, 4, ".png") == 0 &&
         name.find_first_not_of("0123456789") == digits;
}

namespace {

log::Level ParseLevel(const std::string& s) {
  if (s == "debug") return log::Level::kDebug;
  if (s == "info") return log::Level::kInfo;
  if (s == "warn") return log::Level::kWarn;
  if (s == "error") return log::Level::kError;
  if (s == "off") return log::Level::kOff;
  Fail("--log-level must be debug, info, warn, error or off, got '", s, "'");
}

}  // namespace

void InstallLogger(const std::string& level_name) {
  const log::Level level = ParseLevel(level_name);
  auto logger = spdlog::get("nslslam");
  if (!logger) logger = spdlog::stderr_color_mt("nslslam");
  logger->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  logger->set_level(spdlog::level::trace);
  log::SetSink(
      [logger](log::Level l, const std::string& m) {
        switch (l) {
          case log::Level::kDebug:
            logger->debug(m);
            break;
          case log::Level::kInfo:
            logger->info(m);
            break;
          case log::Level::kWarn:
            logger->warn(m);
            break;
          default:
            logger->error(m);
            break;
        }
      },
      level);
}

}  // namespace nsl::app

int main(int argc, char** argv) {
  using namespace nsl::app;
  Context ctx;
  CLI::App app{
      "nslslam: structured-light SLAM. Decodes projected-dot IR images into metric depth, tracks "
      "and maps with it, and evaluates trajectories, depth and reconstructions."};
  app.set_version_flag("--version", "nslslam 0.1.0");
  app.require_subcommand(1);
  app.fallthrough();
  app.add_option("--config", ctx.flags.config_file, "YAML config file overriding the defaults")
      ->check(CLI::ExistingFile);
  app.add_option("--set", ctx.flags.sets, "override one config value: section.key=value")
      ->type_name("KEY=VALUE");
  app.add_option("--threads", ctx.flags.threads,
                 "worker threads (0 = all cores; 1 = one thread in all, reproducible)")
      ->check(CLI::Range(0, 1024));
  app.add_option("--log-level", ctx.flags.log_level, "debug | info | warn | error | off")
      ->capture_default_str();
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return std::string("nslslam: error: ") + e.what() + " (see --help)\n";
  });

  AddSynthCommand(app, ctx);
  AddDepthCommand(app, ctx);
  AddEvalCommand(app, ctx);
  AddRenderCommand(app, ctx);
  AddExportCommand(app, ctx);
  AddBatchCommand(app, ctx);
  AddAblateCommand(app, ctx);
  AddSweepCommand(app, ctx);
  AddTrainDepthCommand(app, ctx);
  AddConfigCommand(app, ctx);
  AddInfoCommand(app, ctx);
  AddDemoCommand(app, ctx);
  AddRunCommand(app, ctx);
  AddReportCommand(app, ctx);

  // Whatever went to stdout (help, JSON, YAML) must have arrived: a full disk or a closed pipe is
  // an error, not a success.
  const auto written = [](int code) {
    std::cout.flush();
    if (code != 0 || std::cout) return code;
    std::cerr << "nslslam: error: stdout: write failed" << std::endl;
    return 1;
  };
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return written(app.exit(e));
  } catch (const CLI::CallForAllHelp& e) {
    return written(app.exit(e));
  } catch (const CLI::CallForVersion& e) {
    return written(app.exit(e));
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  } catch (const nsl::Error& e) {
    std::cerr << "nslslam: error: " << e.what() << std::endl;
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "nslslam: internal error: " << e.what() << std::endl;
    return 3;
  }
  return written(ctx.exit_code);
}
