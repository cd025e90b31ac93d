#include "nslslam/synth/mesh_loader.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"

namespace fs = std::filesystem;

namespace nsl::synth {
namespace {

float SrgbToLinear(float s) {
  return s <= 0.04045f ? s / 12.92f : std::pow((s + 0.055f) / 1.055f, 2.4f);
}

void FinishScene(Scene& scene, const std::string& path) {
  Require(!scene.triangles.empty(), path, ": mesh has no faces");
  Box3 box;
  for (const auto& v : scene.vertices) box.extend(v.cast<double>());
  scene.room = box;
  scene.boxes_describe_free_space = false;
  scene.Validate();
}

// The material of meshes without colours: a neutral plaster-like noise.
Material DefaultMaterial() {
  Material m;
  m.kind = TextureKind::kNoise;
  m.color_a = Vec3f(0.75f, 0.72f, 0.68f);
  m.color_b = Vec3f(0.35f, 0.33f, 0.3f);
  m.scale = 0.05f;
  return m;
}

Image<Vec3f> LoadTexture(const std::string& file) {
  const ImageRgb8 img = io::ReadRgb8(file);
  Image<Vec3f> tex(img.width(), img.height(), Vec3f::Zero());
  for (size_t i = 0; i < img.size(); ++i) {
    const Rgb8& p = img.data()[i];
    tex.data()[i] =
        Vec3f(SrgbToLinear(p.r / 255.0f), SrgbToLinear(p.g / 255.0f), SrgbToLinear(p.b / 255.0f));
  }
  return tex;
}

// Reads an .mtl file into name -> material index (Kd colours, map_Kd textures).
void ReadMtl(const fs::path& path, Scene& scene, std::map<std::string, int>& by_name) {
  std::ifstream in(path);
  Require(in.good(), path.string(), ": cannot open material library");
  std::string line, current;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream ss(line);
    std::string key;
    if (!(ss >> key) || key[0] == '#') continue;
    const std::string where = Str(path.string(), ":", line_no);
    if (key == "newmtl") {
      Require(static_cast<bool>(ss >> current), where, ": newmtl without a name");
      Material m;
      m.kind = TextureKind::kSolid;
      m.color_a = Vec3f(0.7f, 0.7f, 0.7f);
      by_name[current] = scene.AddMaterial(m);
    } else if (key == "Kd") {
      Require(!current.empty(), where, ": Kd before newmtl");
      float r = 0, g = 0, b = 0;
      Require(static_cast<bool>(ss >> r >> g >> b), where, ": Kd needs three numbers");
      scene.materials[by_name[current]].color_a = Vec3f(r, g, b);
    } else if (key == "map_Kd") {
      Require(!current.empty(), where, ": map_Kd before newmtl");
      std::string file;
      std::getline(ss >> std::ws, file);
      while (!file.empty() && (file.back() == '\r' || file.back() == ' ')) file.pop_back();
      Require(!file.empty(), where, ": map_Kd without a file");
      scene.textures.push_back(LoadTexture((path.parent_path() / file).string()));
      Material& m = scene.materials[by_name[current]];
      m.kind = TextureKind::kImage;
      m.texture = static_cast<int>(scene.textures.size()) - 1;
    }
  }
}

int ParseIndex(const std::string& tok, int count, const std::string& where, const char* what) {
  const double v = io::ParseNumber(tok, where, what);
  Require(v == std::floor(v) && v != 0, where, ": ", what, " index must be a non-zero integer");
  const int i = static_cast<int>(v);
  const int idx = i > 0 ? i - 1 : count + i;
  Require(idx >= 0 && idx < count, where, ": ", what, " index ", i, " out of range (", count,
          " defined)");
  return idx;
}

}  // namespace

Scene LoadObj(const std::string& path) {
  std::ifstream in(path);
  Require(in.good(), path, ": cannot open mesh file");
  std::vector<Vec3f> pos, col;
  std::vector<Eigen::Vector2f> uv;
  Scene scene;
  std::map<std::string, int> materials;
  int current = -1;  // -1: vertex colours or the default material
  int default_material = -1;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream ss(line);
    std::string key;
    if (!(ss >> key) || key[0] == '#') continue;
    const std::string where = Str(path, ":", line_no);
    std::vector<std::string> tok;
    for (std::string t; ss >> t;) tok.push_back(t);
    if (key == "v") {
      Require(tok.size() == 3 || tok.size() == 4 || tok.size() == 6 || tok.size() == 7, where,
              ": 'v' needs x y z [w] or x y z r g b");
      Vec3f p = Vec3f::Zero();
      for (int k = 0; k < 3; ++k) p[k] = static_cast<float>(io::ParseNumber(tok[k], where, "v"));
      Require(p.allFinite(), where, ": vertex is not finite");
      pos.push_back(p);
      if (tok.size() >= 6) {
        Vec3f c = Vec3f::Zero();
        for (int k = 0; k < 3; ++k)
          c[k] = static_cast<float>(io::ParseNumber(tok[3 + k], where, "colour"));
        col.push_back(c);
      }
    } else if (key == "vt") {
      Require(tok.size() >= 2, where, ": 'vt' needs u v");
      uv.emplace_back(static_cast<float>(io::ParseNumber(tok[0], where, "u")),
                      static_cast<float>(io::ParseNumber(tok[1], where, "v")));
    } else if (key == "mtllib") {
      Require(!tok.empty(), where, ": mtllib without a file");
      ReadMtl(fs::path(path).parent_path() / tok[0], scene, materials);
    } else if (key == "usemtl") {
      Require(!tok.empty(), where, ": usemtl without a name");
      auto it = materials.find(tok[0]);
      Require(it != materials.end(), where, ": unknown material '", tok[0], "'");
      current = it->second;
    } else if (key == "f") {
      Require(tok.size() >= 3, where, ": a face needs at least 3 vertices");
      std::vector<int> vi, ti;
      for (const auto& t : tok) {
        const size_t s1 = t.find('/');
        vi.push_back(ParseIndex(t.substr(0, s1), static_cast<int>(pos.size()), where, "vertex"));
        if (s1 != std::string::npos) {
          const size_t s2 = t.find('/', s1 + 1);
          const std::string vt =
              t.substr(s1 + 1, s2 == std::string::npos ? std::string::npos : s2 - s1 - 1);
          ti.push_back(vt.empty() ? -1
                                  : ParseIndex(vt, static_cast<int>(uv.size()), where, "texture"));
        } else {
          ti.push_back(-1);
        }
      }
      int mat = current;
      const bool textured = mat >= 0 && scene.materials[mat].kind == TextureKind::kImage;
      if (mat < 0 && col.size() != pos.size()) {
        if (default_material < 0) default_material = scene.AddMaterial(DefaultMaterial());
        mat = default_material;
      }
      // Each face gets its own vertices so that UVs and colours are per face corner.
      for (size_t k = 1; k + 1 < vi.size(); ++k) {
        const size_t corner[3] = {0, k, k + 1};
        const int32_t base = static_cast<int32_t>(scene.vertices.size());
        for (size_t c : corner) {
          scene.vertices.push_back(pos[vi[c]]);
          scene.vertex_colors.push_back(col.size() == pos.size() ? col[vi[c]]
                                                                 : Vec3f(0.7f, 0.7f, 0.7f));
          if (textured) {
            Require(ti[c] >= 0, where, ": textured material needs texture coordinates");
            scene.vertex_uv.push_back(uv[ti[c]]);
          } else {
            scene.vertex_uv.emplace_back(0.0f, 0.0f);
          }
        }
        scene.triangles.push_back({base, base + 1, base + 2});
        scene.triangle_material.push_back(mat);
      }
    }
  }
  FinishScene(scene, path);
  return scene;
}

Scene LoadMeshScene(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".obj") return LoadObj(path);
  Require(ext == ".ply", path, ": unsupported mesh format (expected .ply or .obj)");
  const TriangleMesh m = io::ReadTriangleMesh(path);
  Scene scene;
  scene.vertices = m.vertices;
  scene.triangles = m.faces;
  if (m.colors.size() == m.vertices.size()) {
    scene.vertex_colors.reserve(m.colors.size());
    for (const auto& c : m.colors) {
      scene.vertex_colors.emplace_back(SrgbToLinear(c[0] / 255.0f), SrgbToLinear(c[1] / 255.0f),
                                       SrgbToLinear(c[2] / 255.0f));
    }
    scene.triangle_material.assign(scene.triangles.size(), -1);
  } else {
    scene.triangle_material.assign(scene.triangles.size(), scene.AddMaterial(DefaultMaterial()));
  }
  FinishScene(scene, path);
  return scene;
}

}  // namespace nsl::synth
