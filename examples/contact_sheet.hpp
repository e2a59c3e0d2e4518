// A contact sheet: rows of skeletons (source, targets) over a few frames,
// drawn side by side in one PNG (examples only).
//
// View: orthographic, from the side of the walking direction turned 30
// degrees towards the camera (so left and right limbs separate); one metric
// scale for every row, so sizes compare; each panel follows the character's
// root horizontally; a ground line at the row's lowest joint over the clip.
// Colours: left side blue, right side red, centre dark grey (sides from the
// joint names, joint_map.hpp's parser, inherited down the tree); joints that
// are within 2 cm of the row's ground and slower than 0.35 m/s are marked green
// (contacts).
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "png_writer.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/skeleton.hpp"

namespace upe_example {

struct SheetRow {
  std::string label;
  const upe::Skeleton* skeleton = nullptr;
  std::vector<glm::vec3> world;  // frames * joints
  double frame_time = 1.0 / 30.0;
};

[[nodiscard]] inline upe::Status write_contact_sheet(const std::string& path, const std::vector<SheetRow>& rows,
                                                     int frames, int columns, const std::string& title) {
  if (rows.empty() || frames < 1 || columns < 1)
    return upe::Status::error(upe::ErrorCode::invalid_argument, "contact sheet: nothing to draw");
  for (const SheetRow& r : rows)
    if (r.skeleton == nullptr || r.world.size() != static_cast<std::size_t>(r.skeleton->joint_count()) * frames)
      return upe::Status::error(upe::ErrorCode::size_mismatch, "contact sheet: row '%s' has %zu positions",
                                r.label.c_str(), r.world.size());
  columns = std::min(columns, frames);
  // View direction from the first row's root path (xz).
  const upe::Skeleton& s0 = *rows[0].skeleton;
  const std::size_t J0 = static_cast<std::size_t>(s0.joint_count());
  glm::vec3 d = rows[0].world[(static_cast<std::size_t>(frames) - 1) * J0] - rows[0].world[0];
  d.y = 0.0f;
  if (glm::length(d) < 0.2f) d = glm::vec3(1.0f, 0.0f, 0.0f);
  d = glm::normalize(d);
  const float tilt = 0.52f;  // 30 degrees
  const glm::vec3 right(d.x * std::cos(tilt) - d.z * std::sin(tilt), 0.0f, d.x * std::sin(tilt) + d.z * std::cos(tilt));
  // Heights per row (lowest joint over the clip) and the common scale.
  std::vector<float> floor(rows.size()), top(rows.size());
  float tallest = 0.0f;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    float lo = 1e30f, hi = -1e30f;
    for (const glm::vec3& p : rows[r].world) {
      lo = std::min(lo, p.y);
      hi = std::max(hi, p.y);
    }
    floor[r] = lo;
    top[r] = hi;
    tallest = std::max(tallest, hi - lo);
  }
  const int panel_w = 220, panel_h = 300, label_h = 26, margin = 14;
  const float ppm = static_cast<float>(panel_h - 40) / std::max(tallest, 0.1f);
  const int W = columns * panel_w + 2 * margin;
  const int H = label_h + 22 + static_cast<int>(rows.size()) * (panel_h + label_h) + margin;
  Canvas c(W, H, Rgb{250, 250, 248});
  c.text(margin, 8, title, 2, Rgb{20, 20, 20});
  const Rgb left{40, 90, 220}, rgt{220, 50, 40}, mid{60, 60, 60}, ground{170, 170, 160}, contact{20, 170, 60};
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const upe::Skeleton& s = *rows[r].skeleton;
    const std::size_t J = static_cast<std::size_t>(s.joint_count());
    std::vector<int> side(J, 0);
    for (std::size_t j = 0; j < J; ++j) {
      side[j] = upe::parse_joint_name(s.names[j]).side;
      if (side[j] == 0 && s.parents[j] >= 0) side[j] = side[static_cast<std::size_t>(s.parents[j])];
    }
    const int y0 = label_h + 22 + static_cast<int>(r) * (panel_h + label_h);
    c.text(margin, y0, rows[r].label, 2, Rgb{20, 20, 20});
    for (int col = 0; col < columns; ++col) {
      const int f = columns == 1 ? 0 : static_cast<int>(std::lround(double(col) * (frames - 1) / (columns - 1)));
      const glm::vec3* P = rows[r].world.data() + static_cast<std::size_t>(f) * J;
      const float cx = static_cast<float>(margin + col * panel_w + panel_w / 2);
      const float gy = static_cast<float>(y0 + label_h + panel_h - 20);
      const float root_u = glm::dot(P[0], right);
      auto px = [&](const glm::vec3& p) { return cx + (glm::dot(p, right) - root_u) * ppm; };
      auto py = [&](const glm::vec3& p) { return gy - (p.y - floor[r]) * ppm; };
      c.line(cx - 0.45f * panel_w, gy, cx + 0.45f * panel_w, gy, 2.0f, ground);
      // Panel frame and frame number.
      c.text(static_cast<int>(cx) - panel_w / 2 + 6, y0 + label_h, "F" + std::to_string(f), 1, Rgb{120, 120, 120});
      // Far side first (depth along the view axis), then the near side.
      for (int pass = 0; pass < 2; ++pass)
        for (std::size_t j = 1; j < J; ++j) {
          const int p = s.parents[j];
          if (p < 0) continue;
          const bool far_side = side[j] == 1;  // camera sees the character's right side first... both drawn
          if ((pass == 0) != far_side) continue;
          const Rgb col_j = side[j] > 0 ? left : side[j] < 0 ? rgt : mid;
          c.line(px(P[p]), py(P[p]), px(P[j]), py(P[j]), 3.0f, col_j);
        }
      for (std::size_t j = 0; j < J; ++j) {
        c.disc(px(P[j]), py(P[j]), 2.0f, Rgb{30, 30, 30});
        const int g = f + 1 < frames ? f + 1 : f - 1;
        if (g < 0) continue;
        const glm::vec3 q = rows[r].world[static_cast<std::size_t>(g) * J + j];
        const double v = std::hypot(double(q.x - P[j].x), double(q.z - P[j].z)) / rows[r].frame_time;
        if (P[j].y - floor[r] < 0.02f && v < 0.35) c.disc(px(P[j]), py(P[j]), 4.0f, contact);
      }
    }
  }
  return write_png(path, c);
}

}  // namespace upe_example
