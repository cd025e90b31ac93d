#include <gtest/gtest.h>

#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"
#include "nslslam/synth/trajectory_gen.h"
#include "test_util.h"

namespace nsl::synth {
namespace {

TEST(Presets, AllEightBuildDeterministicallyWithRealisticRooms) {
  ASSERT_EQ(PresetNames().size(), 8u);
  for (const auto& name : PresetNames()) {
    const Scene a = BuildPreset(name, 3), b = BuildPreset(name, 3), c = BuildPreset(name, 4);
    EXPECT_NO_THROW(a.Validate());
    EXPECT_EQ(a.vertices, b.vertices) << name;
    EXPECT_NE(a.vertices.size() == c.vertices.size() && a.vertices == c.vertices, true) << name;
    const Vec3 size = a.room.sizes();
    EXPECT_GE(std::min(size.x(), size.y()), 3.0) << name;
    EXPECT_LE(std::max(size.x(), size.y()), 8.0) << name;
    EXPECT_GE(a.obstacles.size(), 5u) << name;  // furniture
    EXPECT_EQ(a.large_planes.size(), 1u) << name;
    // Colour variation exists (textures, not one flat colour).
    Vec3f lo = Vec3f::Constant(1), hi = Vec3f::Zero();
    for (size_t t = 0; t < a.num_triangles(); t += 7) {
      const Vec3f al = a.Albedo(static_cast<int>(t), a.vertices[a.triangles[t][0]], 0, 0);
      lo = lo.cwiseMin(al);
      hi = hi.cwiseMax(al);
    }
    EXPECT_GT((hi - lo).minCoeff(), 0.3f) << name;
  }
  test::ExpectErrorContaining([] { BuildPreset("kitchen9", 0); }, {"kitchen9", "office0"});
}

TEST(RayCaster, DepthEqualsRayDistanceAlongTheOpticalAxis) {
  const Scene scene = BuildPreset("office0", 0);
  const RayCaster caster(scene);
  ThreadPool pool(2);
  const PinholeCamera cam(120, 120, 79.5, 59.5, 160, 120);
  const Vec3 c = scene.room.center();
  const SE3 pose = LookAt(Vec3(c.x(), c.y(), 1.4), Vec3(scene.room.max().x(), c.y() + 0.3, 1.0));
  const GBuffer g = caster.Render(cam, pose, pool);
  int checked = 0;
  for (int y = 0; y < cam.height; y += 7) {
    for (int x = 0; x < cam.width; x += 7) {
      ASSERT_GT(g.depth(x, y), 0.0f);  // a closed room: every ray hits
      const Vec3 dc = Vec3((x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy, 1.0);
      const Vec3 dir = pose.Rotation() * dc.normalized();
      const float t = caster.Cast(pose.Translation().cast<float>(), dir.cast<float>());
      EXPECT_NEAR(g.depth(x, y), t / dc.norm(), 2e-4 * t) << x << "," << y;
      // The hit point is where the depth says it is.
      const Vec3 p = pose * cam.Backproject(x, y, g.depth(x, y));
      EXPECT_LT((p - g.point(x, y).cast<double>()).norm(), 1e-4 * t);
      ++checked;
    }
  }
  EXPECT_GT(checked, 300);
}

TEST(RayCaster, OcclusionAlongASegment) {
  Scene s;
  s.room = Box3(Eigen::Vector3d(-5, -5, -5), Eigen::Vector3d(5, 5, 5));
  const int m = s.AddMaterial(Material{});
  s.AddBox(Vec3f(-0.5f, -0.5f, 1.0f), Vec3f(0.5f, 0.5f, 1.2f), m);
  const RayCaster caster(s);
  EXPECT_TRUE(caster.Occluded(Vec3f(0, 0, 0), Vec3f(0, 0, 3)));
  EXPECT_FALSE(caster.Occluded(Vec3f(2, 0, 0), Vec3f(2, 0, 3)));
  EXPECT_NEAR(caster.Cast(Vec3f(0, 0, 0), Vec3f(0, 0, 1)), 1.0f, 1e-5f);
}

TEST(TrajectoryGen, StaysInFreeSpaceWithinSpeedLimitsFacesThePlaneAndLoops) {
  for (const auto& name : PresetNames()) {
    const Scene scene = BuildPreset(name, 0);
    const RayCaster caster(scene);
    TrajectoryOptions o;
    o.frames = 300;
    o.seed = 11;
    const GeneratedTrajectory t = GenerateTrajectory(caster, o);
    ASSERT_EQ(t.poses.size(), 300u) << name;
    for (size_t i = 0; i < t.poses.size(); ++i) {
      const Vec3 p = t.poses[i].world_from_cam.Translation();
      EXPECT_TRUE(scene.room.contains(p)) << name << " frame " << i;
      for (const Box3& b : scene.obstacles) EXPECT_FALSE(b.contains(p)) << name << " frame " << i;
      EXPECT_NEAR(t.poses[i].timestamp, i / 30.0, 1e-12);
      if (i > 0) {
        const SE3 rel = t.poses[i - 1].world_from_cam.Inverse() * t.poses[i].world_from_cam;
        EXPECT_LE(rel.TranslationNorm() * 30.0, 0.5 + 1e-9) << name << " frame " << i;
        EXPECT_LE(rel.AngleRad() * 30.0, 60 * M_PI / 180 + 1e-9) << name << " frame " << i;
      }
    }
    EXPECT_GE(t.plane_segment_begin, 0) << name;
    EXPECT_GT(t.plane_segment_end - t.plane_segment_begin, 10) << name;
    EXPECT_GT(t.loop_frame, 150) << name;
    // The plane-facing frames look at the plane: optical axis roughly along +x (the plain wall).
    const int mid = (t.plane_segment_begin + t.plane_segment_end) / 2;
    const Vec3 axis = t.poses[mid].world_from_cam.Rotation().col(2);
    EXPECT_GT(axis.x(), 0.8) << name;
    // ... and see nothing but the plane and a strip of floor (a geometrically weak view: depth
    // alone does not observe the slide along the wall-floor line), at the presets' 75 x 47 degree
    // field of view, on every segment frame.
    for (int f = t.plane_segment_begin; f < t.plane_segment_end; ++f) {
      const ViewContent v = ViewContentOf(caster, t.poses[f].world_from_cam, 75.0, 47.0);
      EXPECT_EQ(v.other, 0.0) << name << " frame " << f;
      EXPECT_GT(v.floor, 0.1) << name << " frame " << f;
      EXPECT_GT(v.plane, 0.5) << name << " frame " << f;
    }
    // Deterministic.
    const GeneratedTrajectory t2 = GenerateTrajectory(caster, o);
    EXPECT_EQ(t2.poses.back().world_from_cam.Matrix(), t.poses.back().world_from_cam.Matrix());
  }
}

}  // namespace
}  // namespace nsl::synth
