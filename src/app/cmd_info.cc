// nslslam info --sequence DIR: what a sequence holds, as JSON.

#include "app.h"
#include "nslslam/core/log.h"

namespace nsl::app {
namespace {

nlohmann::json CameraJson(const PinholeCamera& c) {
  return {{"width", c.width}, {"height", c.height}, {"fx", c.fx},
          {"fy", c.fy},       {"cx", c.cx},         {"cy", c.cy}};
}

}  // namespace

void AddInfoCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "info", "detect a sequence's format (own SL format, TUM RGB-D, Replica) and describe it");
  auto dir = std::make_shared<std::string>();
  cmd->add_option("--sequence", *dir, "sequence directory")->required();
  cmd->callback([&ctx, dir] {
    ctx.Prepare();
    const io::Sequence seq = io::OpenSequence(*dir, ctx.config.sequence);
    nlohmann::json j;
    j["format"] = seq.format;
    j["root"] = seq.root;
    j["num_frames"] = seq.size();
    j["mode"] = ToName(seq.rig.mode);
    j["fps"] = seq.rig.fps;
    j["rgb"] = CameraJson(seq.rig.rgb);
    if (seq.rig.has_ir()) {
      j["ir_left"] = CameraJson(seq.rig.ir_left);
      j[seq.rig.mode == SlMode::kStereo ? "ir_right" : "projector"] = CameraJson(seq.rig.right);
      j["baseline_m"] = seq.rig.baseline();
    }
    nlohmann::json parts = nlohmann::json::array();
    for (auto [p, name] : {std::pair{io::kIrLeft, "ir_left"},
                           {io::kIrRight, "ir_right"},
                           {io::kRgb, "rgb"},
                           {io::kDepthGt, "depth_gt"},
                           {io::kSensorDepth, "sensor_depth"}}) {
      if (seq.has(p)) parts.push_back(name);
    }
    j["parts"] = parts;
    j["groundtruth_poses"] = seq.groundtruth.size();
    j["reference_poses"] = seq.reference.size();
    j["scene_mesh"] = seq.scene_mesh;
    if (seq.size() > 0) {
      j["duration_s"] = seq.frames.back().timestamp - seq.frames.front().timestamp;
    }
    PrintJson(j);
  });
}

}  // namespace nsl::app
