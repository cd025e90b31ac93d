#include "nslslam/synth/presets.h"

#include <cmath>
#include <random>

#include "nslslam/core/error.h"

namespace nsl::synth {
namespace {

struct RoomSpec {
  const char* name;
  float width, depth, height;  // x, y, z extents (m)
  int tables, chairs, shelves, boxes, cylinders, spheres, posters;
  bool office;
};

constexpr RoomSpec kSpecs[] = {
    {"room0", 6.5f, 4.8f, 2.7f, 2, 3, 2, 4, 3, 3, 4, false},
    {"room1", 5.0f, 4.0f, 2.6f, 1, 2, 2, 5, 2, 2, 3, false},
    {"room2", 7.5f, 5.0f, 2.8f, 2, 4, 3, 5, 3, 4, 5, false},
    {"office0", 4.0f, 3.4f, 2.6f, 1, 2, 1, 3, 2, 1, 2, true},
    {"office1", 5.5f, 4.2f, 2.7f, 2, 3, 2, 4, 2, 2, 3, true},
    {"office2", 8.0f, 6.0f, 3.0f, 3, 5, 3, 6, 4, 3, 6, true},
    {"office3", 7.0f, 5.5f, 2.8f, 3, 4, 2, 5, 3, 2, 4, true},
    {"office4", 6.0f, 5.0f, 2.7f, 2, 3, 2, 4, 3, 3, 4, true},
};

// Depth (m) of the furniture-free bay in front of the large untextured wall.
constexpr float kBayDepth = 1.6f;

class Builder {
 public:
  Builder(const RoomSpec& spec, uint32_t seed) : spec_(spec), rng_(seed) {}

  Scene Build() {
    const float W = spec_.width, D = spec_.depth, H = spec_.height;
    scene_.room = Box3(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(W, D, H));
    // Floor, ceiling and walls (normals pointing into the room).
    // Floors: carpet-like blotches (2D texture, so features exist where the plane segment sees
    // only the plain wall and a strip of floor); one-dimensional stripes or big tiles would leave
    // those views without usable features.
    const int floor_m = scene_.AddMaterial(RandomMaterial(TextureKind::kBlotches,
                                                          spec_.office ? 0.12f : 0.08f));
    const int ceil_m = scene_.AddMaterial(Solid(Vec3f(0.85f, 0.85f, 0.82f)));
    const int wall_tex = scene_.AddMaterial(RandomMaterial(TextureKind::kNoise, 0.08f));
    const int wall_tex2 = scene_.AddMaterial(RandomMaterial(TextureKind::kBlotches, 0.12f));
    const int plain = scene_.AddMaterial(Solid(RandomPastel()));
    const Vec3f p000(0, 0, 0), pW00(W, 0, 0), pWD0(W, D, 0), p0D0(0, D, 0);
    const Vec3f z(0, 0, H);
    scene_.AddQuad(p000, pW00, pWD0, p0D0, floor_m, 8, 8);
    scene_.AddQuad(p000 + z, p0D0 + z, pWD0 + z, pW00 + z, ceil_m, 4, 4);
    // Wall y = 0 (normal +y), x = W (normal -x), y = D (normal -y), x = 0 (normal +x).
    // The large untextured wall is x = W.
    scene_.AddQuad(p000, p000 + z, pW00 + z, pW00, wall_tex, 6, 3);
    scene_.AddQuad(pW00, pW00 + z, pWD0 + z, pWD0, plain, 6, 3);
    scene_.AddQuad(pWD0, pWD0 + z, p0D0 + z, p0D0, wall_tex2, 6, 3);
    scene_.AddQuad(p0D0, p0D0 + z, p000 + z, p000, wall_tex, 6, 3);
    scene_.large_planes.emplace_back(Eigen::Vector3d(W - 0.01, 0, 0), Eigen::Vector3d(W, D, H));
    // The bay in front of it stays bare: the plane segment's camera stands ~1.1 m from the wall
    // and must see nothing but the wall and a strip of floor (a geometrically weak view). Only a
    // stretch of the wall, so that the rest of the room near it keeps its furniture.
    const float bay = std::min(D - 0.4f, 3.4f), y0 = U(0.2f, D - 0.2f - bay);
    scene_.plane_bay = Box3(Eigen::Vector3d(W - kBayDepth, y0, 0), Eigen::Vector3d(W, y0 + bay, H));

    // Keep a central corridor free for the camera; furniture goes near the walls.
    for (int i = 0; i < spec_.shelves; ++i) PlaceShelf();
    for (int i = 0; i < spec_.tables; ++i) PlaceTable();
    for (int i = 0; i < spec_.chairs; ++i) PlaceChair();
    for (int i = 0; i < spec_.boxes; ++i) PlaceBox();
    for (int i = 0; i < spec_.cylinders; ++i) PlaceCylinder();
    for (int i = 0; i < spec_.spheres; ++i) PlaceSphere();
    for (int i = 0; i < spec_.posters; ++i) PlacePoster();
    return std::move(scene_);
  }

 private:
  float U(float a, float b) { return std::uniform_real_distribution<float>(a, b)(rng_); }
  int I(int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng_); }

  Vec3f RandomColor() {
    const float h = U(0, 6), s = U(0.3f, 0.8f), v = U(0.35f, 0.9f);
    const int k = static_cast<int>(h) % 6;
    const float f = h - std::floor(h);
    const float p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
    switch (k) {
      case 0: return {v, t, p};
      case 1: return {q, v, p};
      case 2: return {p, v, t};
      case 3: return {p, q, v};
      case 4: return {t, p, v};
      default: return {v, p, q};
    }
  }
  Vec3f RandomPastel() { return Vec3f::Constant(0.55f) + 0.35f * RandomColor(); }
  Material Solid(const Vec3f& c) {
    Material m;
    m.kind = TextureKind::kSolid;
    m.color_a = c;
    m.seed = static_cast<uint32_t>(rng_());
    return m;
  }
  Material RandomMaterial(TextureKind kind, float scale) {
    Material m;
    m.kind = kind;
    m.color_a = RandomColor();
    m.color_b = RandomColor() * 0.6f;
    m.scale = scale * U(0.7f, 1.4f);
    m.seed = static_cast<uint32_t>(rng_());
    return m;
  }
  int ObjectMaterial() {
    static constexpr TextureKind kKinds[] = {TextureKind::kNoise, TextureKind::kChecker,
                                             TextureKind::kStripes, TextureKind::kBlotches};
    return scene_.AddMaterial(RandomMaterial(kKinds[I(0, 3)], U(0.03f, 0.12f)));
  }

  // Footprint placement: a free axis-aligned rectangle of size sx x sy, optionally against a wall,
  // outside the central free zone, not overlapping earlier footprints (with a gap).
  bool Place(float sx, float sy, bool against_wall, Eigen::Vector2f* lo, int walls = 4) {
    const float W = spec_.width, D = spec_.depth;
    const Eigen::AlignedBox2f bay(scene_.plane_bay.min().head<2>().cast<float>(),
                                  scene_.plane_bay.max().head<2>().cast<float>());
    for (int attempt = 0; attempt < 200; ++attempt) {
      float x, y;
      if (against_wall) {
        switch (I(0, walls - 1)) {
          case 0: x = U(0.05f, W - sx - 0.05f), y = 0.02f; break;
          case 1: x = U(0.05f, W - sx - 0.05f), y = D - sy - 0.02f; break;
          case 2: x = 0.02f, y = U(0.05f, D - sy - 0.05f); break;
          default: x = W - sx - 0.02f, y = U(0.05f, D - sy - 0.05f); break;
        }
      } else {
        x = U(0.3f, W - sx - 0.3f);
        y = U(0.3f, D - sy - 0.3f);
      }
      // The untextured wall (x = W) stays bare, and so does the bay in front of it.
      if (against_wall && x + sx > W - 0.6f) continue;
      if (x < 0 || y < 0 || x + sx > W || y + sy > D) continue;
      const Eigen::AlignedBox2f box(Eigen::Vector2f(x, y), Eigen::Vector2f(x + sx, y + sy));
      // Central free zone: an ellipse-ish rectangle of half the room.
      const Eigen::AlignedBox2f centre(Eigen::Vector2f(0.3f * W, 0.3f * D),
                                       Eigen::Vector2f(0.7f * W, 0.7f * D));
      if (box.intersects(centre) || box.intersects(bay)) continue;
      bool ok = true;
      for (const auto& f : footprints_) {
        Eigen::AlignedBox2f grown = f;
        grown.extend(f.min() - Eigen::Vector2f(0.25f, 0.25f));
        grown.extend(f.max() + Eigen::Vector2f(0.25f, 0.25f));
        if (grown.intersects(box)) {
          ok = false;
          break;
        }
      }
      if (!ok) continue;
      footprints_.push_back(box);
      *lo = box.min();
      return true;
    }
    return false;
  }

  void PlaceTable() {
    const float sx = U(0.9f, 1.6f), sy = U(0.6f, 0.9f), h = U(0.70f, 0.78f);
    Eigen::Vector2f lo;
    if (!Place(sx, sy, I(0, 1) == 0, &lo)) return;
    const int top = ObjectMaterial(), leg = scene_.AddMaterial(Solid(RandomColor() * 0.4f));
    const float x = lo.x(), y = lo.y(), t = 0.04f, lw = 0.035f;
    scene_.AddBox(Vec3f(x, y, h - t), Vec3f(x + sx, y + sy, h), top, false);
    for (auto [lx, ly] : {std::pair{x + 0.03f, y + 0.03f}, {x + sx - 0.03f - lw, y + 0.03f},
                          {x + 0.03f, y + sy - 0.03f - lw}, {x + sx - 0.03f - lw, y + sy - 0.03f - lw}}) {
      scene_.AddBox(Vec3f(lx, ly, 0), Vec3f(lx + lw, ly + lw, h - t), leg, false);  // thin legs
    }
    scene_.obstacles.emplace_back(Eigen::Vector3d(x, y, 0), Eigen::Vector3d(x + sx, y + sy, h));
    // Things on the table.
    const int n = I(1, 3);
    for (int i = 0; i < n; ++i) {
      const float bx = U(x + 0.1f, x + sx - 0.3f), by = U(y + 0.1f, y + sy - 0.3f);
      const float bs = U(0.08f, 0.2f);
      scene_.AddBox(Vec3f(bx, by, h), Vec3f(bx + bs, by + U(0.08f, 0.2f), h + U(0.05f, 0.25f)),
                    ObjectMaterial());
    }
  }

  void PlaceChair() {
    const float s = U(0.42f, 0.5f), h = U(0.43f, 0.48f);
    Eigen::Vector2f lo;
    if (!Place(s, s, false, &lo)) return;
    const int seat = ObjectMaterial(), leg = scene_.AddMaterial(Solid(RandomColor() * 0.3f));
    const float x = lo.x(), y = lo.y(), lw = 0.03f;
    scene_.AddBox(Vec3f(x, y, h - 0.05f), Vec3f(x + s, y + s, h), seat, false);
    for (auto [lx, ly] : {std::pair{x, y}, {x + s - lw, y}, {x, y + s - lw}, {x + s - lw, y + s - lw}}) {
      scene_.AddBox(Vec3f(lx, ly, 0), Vec3f(lx + lw, ly + lw, h - 0.05f), leg, false);
    }
    scene_.AddBox(Vec3f(x, y + s - 0.05f, h), Vec3f(x + s, y + s, h + U(0.35f, 0.5f)), seat, false);
    scene_.obstacles.emplace_back(Eigen::Vector3d(x, y, 0), Eigen::Vector3d(x + s, y + s, h + 0.5));
  }

  void PlaceShelf() {
    const float sx = U(0.8f, 1.6f), sy = U(0.3f, 0.4f), h = U(1.2f, 2.0f);
    Eigen::Vector2f lo;
    // Shelves stand against the walls along x (y = 0 or y = D) so their depth is along y.
    if (!Place(sx, sy, true, &lo, 2)) return;
    const int frame = ObjectMaterial();
    const float x = lo.x(), y = lo.y(), t = 0.025f;
    scene_.AddBox(Vec3f(x, y, 0), Vec3f(x + t, y + sy, h), frame, false);
    scene_.AddBox(Vec3f(x + sx - t, y, 0), Vec3f(x + sx, y + sy, h), frame, false);
    const int boards = I(3, 5);
    for (int b = 0; b <= boards; ++b) {
      const float z = b * (h - t) / boards;
      scene_.AddBox(Vec3f(x + t, y, z), Vec3f(x + sx - t, y + sy, z + t), frame, false);
      if (b == boards) break;
      // Books/boxes on each board.
      float cx = x + t + 0.02f;
      while (cx < x + sx - 0.2f) {
        const float bw = U(0.03f, 0.12f), bh = U(0.12f, 0.9f * (h - t) / boards);
        if (I(0, 4) > 0) {
          scene_.AddBox(Vec3f(cx, y + 0.03f, z + t), Vec3f(cx + bw, y + sy - 0.03f, z + t + bh),
                        ObjectMaterial(), false);
        }
        cx += bw + U(0.0f, 0.05f);
      }
    }
    scene_.obstacles.emplace_back(Eigen::Vector3d(x, y, 0), Eigen::Vector3d(x + sx, y + sy, h));
  }

  void PlaceBox() {
    const float sx = U(0.25f, 0.7f), sy = U(0.25f, 0.7f), h = U(0.2f, 0.9f);
    Eigen::Vector2f lo;
    if (!Place(sx, sy, I(0, 2) == 0, &lo)) return;
    scene_.AddBox(Vec3f(lo.x(), lo.y(), 0), Vec3f(lo.x() + sx, lo.y() + sy, h), ObjectMaterial());
    if (I(0, 1)) {  // a smaller box stacked on top
      const float s2 = 0.6f * std::min(sx, sy);
      scene_.AddBox(Vec3f(lo.x() + 0.05f, lo.y() + 0.05f, h),
                    Vec3f(lo.x() + 0.05f + s2, lo.y() + 0.05f + s2, h + U(0.1f, 0.4f)),
                    ObjectMaterial());
    }
  }

  void PlaceCylinder() {
    const bool pole = I(0, 2) == 0;  // thin lamp pole with a shade: a thin structure
    const float r = pole ? 0.02f : U(0.12f, 0.3f), h = pole ? U(1.4f, 1.8f) : U(0.3f, 1.0f);
    Eigen::Vector2f lo;
    const float fp = pole ? 0.4f : 2 * r;
    if (!Place(fp, fp, false, &lo)) return;
    const Vec3f c(lo.x() + fp / 2, lo.y() + fp / 2, 0);
    scene_.AddCylinder(c, r, h, ObjectMaterial(), pole ? 8 : 28);
    if (pole) scene_.AddCylinder(c + Vec3f(0, 0, h), 0.18f, 0.25f, ObjectMaterial(), 24);
  }

  void PlaceSphere() {
    const float r = U(0.1f, 0.3f);
    Eigen::Vector2f lo;
    if (!Place(2 * r, 2 * r, false, &lo)) return;
    scene_.AddSphere(Vec3f(lo.x() + r, lo.y() + r, r), r, ObjectMaterial());
  }

  void PlacePoster() {
    // A thin textured panel on a textured wall (y = 0, y = D or x = 0), above furniture height.
    const float w = U(0.5f, 1.2f), h = U(0.4f, 0.9f), z0 = U(1.1f, spec_.height - h - 0.2f);
    const int m = scene_.AddMaterial(RandomMaterial(TextureKind::kBlotches, U(0.02f, 0.06f)));
    const float t = 0.01f;
    switch (I(0, 2)) {
      case 0: {
        const float x = U(0.2f, spec_.width - w - 0.8f);
        scene_.AddBox(Vec3f(x, 0, z0), Vec3f(x + w, t, z0 + h), m, false);
        break;
      }
      case 1: {
        const float x = U(0.2f, spec_.width - w - 0.8f);
        scene_.AddBox(Vec3f(x, spec_.depth - t, z0), Vec3f(x + w, spec_.depth, z0 + h), m, false);
        break;
      }
      default: {
        const float y = U(0.2f, spec_.depth - w - 0.2f);
        scene_.AddBox(Vec3f(0, y, z0), Vec3f(t, y + w, z0 + h), m, false);
        break;
      }
    }
  }

  const RoomSpec& spec_;
  std::mt19937 rng_;
  Scene scene_;
  std::vector<Eigen::AlignedBox2f> footprints_;
};

}  // namespace

const std::vector<std::string>& PresetNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& s : kSpecs) n.push_back(s.name);
    return n;
  }();
  return names;
}

Scene BuildPreset(const std::string& name, uint32_t seed) {
  for (size_t i = 0; i < std::size(kSpecs); ++i) {
    if (name == kSpecs[i].name) {
      // Mix the preset index into the seed so that presets differ for the same --seed.
      return Builder(kSpecs[i], seed * 7919u + static_cast<uint32_t>(i) * 104729u + 17u).Build();
    }
  }
  std::string known;
  for (const auto& n : PresetNames()) known += (known.empty() ? "" : ", ") + n;
  Fail("unknown preset '", name, "' (known: ", known, ")");
}

}  // namespace nsl::synth
