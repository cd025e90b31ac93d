#pragma once
// Inline SVG plots for report.html (private to the module): line / scatter plots with axes,
// ticks and a legend, horizontal bar charts and colour bars. Written as text so that the page's
// plots need no script and a test can read them.

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

namespace nsl::report {

// Text for HTML / SVG content and attribute values (& < > " ').
std::string Escape(const std::string& text);
// A number for display with `digits` significant digits ("0.0123", "12.3", "1.23e+04").
std::string FormatNumber(double v, int digits = 3);

struct Series {
  std::string label;  // "" = not in the legend
  std::string color = "#333";
  // Points in data units; a non-finite point breaks the line there.
  std::vector<Eigen::Vector2d> points;
  double width = 1.6;
  std::string dash;   // stroke-dasharray, "" = solid
  bool line = true;   // draw the polyline
  double marker = 0;  // radius (px) of a dot at every point, 0 = none
};

// A line series (the aggregate's later fields at their defaults).
inline Series Line(std::string label, std::string color, std::vector<Eigen::Vector2d> points,
                   double width = 1.6, std::string dash = "") {
  Series s;
  s.label = std::move(label);
  s.color = std::move(color);
  s.points = std::move(points);
  s.width = width;
  s.dash = std::move(dash);
  return s;
}

// A single marked point (start / end of a trajectory, a LOST frame).
struct Marker {
  Eigen::Vector2d at;
  std::string color = "#333";
  enum Shape { kCircle, kSquare, kCross } shape = kCircle;
  double size = 4;
  std::string title;  // tooltip
};

// A vertical band over [x0, x1] (e.g. LOST frames on a time axis).
struct Band {
  double x0 = 0, x1 = 0;
  std::string color = "#f4cccc";
};

struct PlotSpec {
  std::string id;     // element id (also a CSS hook)
  std::string title;  // drawn above the plot
  std::string x_label, y_label;
  int width = 600, height = 420;
  bool equal_aspect = false;  // one data unit is as long on both axes (trajectories)
  bool y_from_zero = false;   // the y range includes 0 (errors, counts)
  std::vector<Series> series;
  std::vector<Marker> markers;
  std::vector<Band> bands;
  std::vector<std::string> legend_extra;  // legend entries without a line (e.g. "x LOST")
};

// <svg class="plot" ...> with axes, ticks, grid, the series, markers and legend. A plot without
// any finite point shows "no data" in its frame.
std::string LinePlotSvg(const PlotSpec& spec);

struct Bar {
  std::string label;
  double value = 0;
  std::string color = "#4a7ab5";
  std::string text;  // drawn after the bar ("" = the value)
};

// Horizontal bars on one scale starting at 0.
std::string BarChartSvg(const std::string& id, const std::string& title, const std::string& unit,
                        const std::vector<Bar>& bars, int width);

// A horizontal colour bar (the stops evenly spaced from lo to hi, "#rrggbb") with 5 labelled
// ticks: the legend of a colour-mapped image. `id` names its gradient, unique within the page.
std::string ColorBarSvg(const std::string& id, const std::vector<std::string>& stops, double lo,
                        double hi, const std::string& unit, int width);

}  // namespace nsl::report
