// nslslam config dump: prints the effective configuration (defaults + --config + --set).

#include <iostream>

#include "app.h"

namespace nsl::app {

void AddConfigCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand("config", "inspect the configuration");
  cmd->require_subcommand(1);
  CLI::App* dump = cmd->add_subcommand(
      "dump", "print the effective configuration as YAML (defaults, then --config, then --set)");
  dump->callback([&ctx] {
    ctx.Prepare();
    std::cout << "# nslslam effective configuration\n" << config::DumpYaml(ctx.config.Sections());
  });
}

}  // namespace nsl::app
