#include "svg.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace nsl::report {
namespace {

// Pixel coordinates: a tenth of a pixel is finer than any screen shows, and keeps the page small.
std::string Px(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f", v);
  return buf;
}

// A step of 1, 2 or 5 times a power of ten that splits `range` into about `target` intervals.
double NiceStep(double range, int target) {
  const double raw = range / std::max(1, target);
  const double power = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / power;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * power;
}

// A tick label with as many decimals as the step needs.
std::string TickLabel(double v, double step) {
  const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
  if (std::abs(v) < step * 1e-6) v = 0;  // no "-0.00"
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", std::min(decimals, 9), v);
  return buf;
}

struct Range {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  void Add(double v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  bool valid() const { return lo <= hi; }
  double size() const { return hi - lo; }
  // Padded by `share` of the size on both sides; a single value gets a range around it.
  void Pad(double share) {
    if (!valid()) {
      lo = 0;
      hi = 1;
      return;
    }
    double p = size() * share;
    if (size() < 1e-12) p = std::max(std::abs(lo) * 0.05, 0.05);
    lo -= p;
    hi += p;
  }
};

std::string Text(double x, double y, const std::string& text, const std::string& attrs) {
  return "<text x=\"" + Px(x) + "\" y=\"" + Px(y) + "\" " + attrs + ">" + Escape(text) + "</text>";
}

}  // namespace

std::string Escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string FormatNumber(double v, int digits) {
  if (!std::isfinite(v)) return "–";
  char buf[48];
  const double a = std::abs(v);
  if (a != 0 && (a < 1e-4 || a >= 1e6)) {
    std::snprintf(buf, sizeof(buf), "%.*e", std::max(0, digits - 1), v);
  } else if (a == std::floor(a) && a < 1e6) {
    std::snprintf(buf, sizeof(buf), "%.0f", v);
  } else {
    // Significant digits, not decimals: 0.0123 and 12.3 alike.
    const int before = a < 1 ? 0 : static_cast<int>(std::floor(std::log10(a))) + 1;
    const int leading_zeros = a < 1 ? static_cast<int>(-std::floor(std::log10(a))) - 1 : 0;
    const int decimals = std::max(0, digits - before + leading_zeros);
    std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  }
  return buf;
}

std::string LinePlotSvg(const PlotSpec& s) {
  const double ml = 64, mr = 16, mt = 30, mb = 44;
  const double pw = s.width - ml - mr, ph = s.height - mt - mb;
  Range xr, yr;
  for (const Series& se : s.series)
    for (const Eigen::Vector2d& p : se.points)
      if (p.allFinite()) xr.Add(p.x()), yr.Add(p.y());
  for (const Marker& m : s.markers)
    if (m.at.allFinite()) xr.Add(m.at.x()), yr.Add(m.at.y());
  const bool has_data = xr.valid() && yr.valid();
  for (const Band& b : s.bands) xr.Add(b.x0), xr.Add(b.x1);
  if (s.y_from_zero) yr.Add(0);
  xr.Pad(s.equal_aspect ? 0.05 : 0.0);
  yr.Pad(0.05);
  if (s.y_from_zero && yr.lo < 0 && yr.lo > -yr.size()) yr.lo = 0;
  if (s.equal_aspect) {
    // One scale for both axes: the range that is short for its side grows about its centre.
    const double scale = std::min(pw / xr.size(), ph / yr.size());
    const double cx = 0.5 * (xr.lo + xr.hi), cy = 0.5 * (yr.lo + yr.hi);
    xr.lo = cx - 0.5 * pw / scale, xr.hi = cx + 0.5 * pw / scale;
    yr.lo = cy - 0.5 * ph / scale, yr.hi = cy + 0.5 * ph / scale;
  }
  const double sx = pw / xr.size(), sy = ph / yr.size();
  const auto X = [&](double x) { return ml + (x - xr.lo) * sx; };
  const auto Y = [&](double y) { return mt + ph - (y - yr.lo) * sy; };

  std::string o = "<svg class=\"plot\" id=\"" + Escape(s.id) +
                  "\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(s.width) +
                  "\" height=\"" + std::to_string(s.height) + "\" viewBox=\"0 0 " +
                  std::to_string(s.width) + " " + std::to_string(s.height) +
                  "\" role=\"img\" aria-label=\"" + Escape(s.title) + "\">\n";
  o += "<defs><clipPath id=\"" + Escape(s.id) + "-clip\"><rect x=\"" + Px(ml) + "\" y=\"" + Px(mt) +
       "\" width=\"" + Px(pw) + "\" height=\"" + Px(ph) + "\"/></clipPath></defs>\n";
  o += "<rect x=\"0\" y=\"0\" width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n";
  o += Text(ml, 18, s.title, "class=\"title\" font-size=\"14\" font-weight=\"600\"") + "\n";
  // Bands, then grid and ticks, then data, then the frame and the legend on top.
  o += "<g clip-path=\"url(#" + Escape(s.id) + "-clip)\">";
  for (const Band& b : s.bands)
    o += "<rect x=\"" + Px(X(b.x0)) + "\" y=\"" + Px(mt) + "\" width=\"" +
         Px(std::max(1.0, (b.x1 - b.x0) * sx)) + "\" height=\"" + Px(ph) + "\" fill=\"" + b.color +
         "\"/>";
  o += "</g>\n<g class=\"grid\" stroke=\"#e3e3e3\" stroke-width=\"1\">";
  std::string labels;
  const double xstep = NiceStep(xr.size(), std::max(2, static_cast<int>(pw / 90)));
  for (double v = std::ceil(xr.lo / xstep) * xstep; v <= xr.hi + 1e-9 * xstep; v += xstep) {
    o += "<line x1=\"" + Px(X(v)) + "\" y1=\"" + Px(mt) + "\" x2=\"" + Px(X(v)) + "\" y2=\"" +
         Px(mt + ph) + "\"/>";
    labels += Text(X(v), mt + ph + 16, TickLabel(v, xstep), "text-anchor=\"middle\"");
  }
  const double ystep = NiceStep(yr.size(), std::max(2, static_cast<int>(ph / 60)));
  for (double v = std::ceil(yr.lo / ystep) * ystep; v <= yr.hi + 1e-9 * ystep; v += ystep) {
    o += "<line x1=\"" + Px(ml) + "\" y1=\"" + Px(Y(v)) + "\" x2=\"" + Px(ml + pw) + "\" y2=\"" +
         Px(Y(v)) + "\"/>";
    labels += Text(ml - 6, Y(v) + 4, TickLabel(v, ystep), "text-anchor=\"end\"");
  }
  o += "</g>\n<g class=\"ticks\" font-size=\"11\" fill=\"#444\">" + labels + "</g>\n";
  o += Text(ml + pw / 2, s.height - 8, s.x_label,
            "text-anchor=\"middle\" font-size=\"12\" class=\"axis-label\"") +
       "\n";
  o += "<text transform=\"translate(14," + Px(mt + ph / 2) +
       ") rotate(-90)\" text-anchor=\"middle\" font-size=\"12\" class=\"axis-label\">" +
       Escape(s.y_label) + "</text>\n";

  o += "<g clip-path=\"url(#" + Escape(s.id) + "-clip)\" fill=\"none\">\n";
  for (const Series& se : s.series) {
    if (se.line) {
      std::string d;
      bool pen_down = false;
      for (const Eigen::Vector2d& p : se.points) {
        if (!p.allFinite()) {
          pen_down = false;
          continue;
        }
        d += (pen_down ? "L" : "M") + Px(X(p.x())) + " " + Px(Y(p.y()));
        pen_down = true;
      }
      if (!d.empty())
        o += "<path class=\"series\" data-label=\"" + Escape(se.label) + "\" d=\"" + d +
             "\" stroke=\"" + se.color + "\" stroke-width=\"" + Px(se.width) + "\"" +
             (se.dash.empty() ? "" : " stroke-dasharray=\"" + se.dash + "\"") +
             " stroke-linejoin=\"round\"/>\n";
    }
    if (se.marker > 0) {
      o += "<g fill=\"" + se.color + "\">";
      for (const Eigen::Vector2d& p : se.points)
        if (p.allFinite())
          o += "<circle cx=\"" + Px(X(p.x())) + "\" cy=\"" + Px(Y(p.y())) + "\" r=\"" +
               Px(se.marker) + "\"/>";
      o += "</g>\n";
    }
  }
  for (const Marker& m : s.markers) {
    if (!m.at.allFinite()) continue;
    const double x = X(m.at.x()), y = Y(m.at.y()), r = m.size;
    const std::string title = m.title.empty() ? "" : "<title>" + Escape(m.title) + "</title>";
    if (m.shape == Marker::kCircle)
      o += "<circle cx=\"" + Px(x) + "\" cy=\"" + Px(y) + "\" r=\"" + Px(r) + "\" fill=\"" +
           m.color + "\" stroke=\"#fff\" stroke-width=\"1\">" + title + "</circle>";
    else if (m.shape == Marker::kSquare)
      o += "<rect x=\"" + Px(x - r) + "\" y=\"" + Px(y - r) + "\" width=\"" + Px(2 * r) +
           "\" height=\"" + Px(2 * r) + "\" fill=\"" + m.color +
           "\" stroke=\"#fff\" stroke-width=\"1\">" + title + "</rect>";
    else
      o += "<path d=\"M" + Px(x - r) + " " + Px(y - r) + "L" + Px(x + r) + " " + Px(y + r) + "M" +
           Px(x - r) + " " + Px(y + r) + "L" + Px(x + r) + " " + Px(y - r) + "\" stroke=\"" +
           m.color + "\" stroke-width=\"1.5\">" + title + "</path>";
  }
  o += "\n</g>\n";
  if (!has_data)
    o += Text(ml + pw / 2, mt + ph / 2, "no data",
              "text-anchor=\"middle\" font-size=\"13\" fill=\"#888\"") +
         "\n";
  o += "<rect x=\"" + Px(ml) + "\" y=\"" + Px(mt) + "\" width=\"" + Px(pw) + "\" height=\"" +
       Px(ph) + "\" fill=\"none\" stroke=\"#999\"/>\n";

  // Legend: top right inside the frame.
  std::vector<const Series*> named;
  for (const Series& se : s.series)
    if (!se.label.empty()) named.push_back(&se);
  const size_t rows = named.size() + s.legend_extra.size();
  if (rows > 0) {
    size_t longest = 0;
    for (const Series* se : named) longest = std::max(longest, se->label.size());
    for (const std::string& e : s.legend_extra) longest = std::max(longest, e.size());
    const double lw = 34 + 6.4 * static_cast<double>(longest), lh = 6 + 16.0 * rows;
    const double lx = ml + pw - lw - 6, ly = mt + 6;
    o += "<g class=\"legend\" font-size=\"11\"><rect x=\"" + Px(lx) + "\" y=\"" + Px(ly) +
         "\" width=\"" + Px(lw) + "\" height=\"" + Px(lh) +
         "\" fill=\"#fff\" fill-opacity=\"0.85\" stroke=\"#ccc\"/>";
    double y = ly + 14;
    for (const Series* se : named) {
      o += "<line x1=\"" + Px(lx + 6) + "\" y1=\"" + Px(y - 4) + "\" x2=\"" + Px(lx + 26) +
           "\" y2=\"" + Px(y - 4) + "\" stroke=\"" + se->color + "\" stroke-width=\"" +
           Px(std::min(3.0, std::max(2.0, se->width))) + "\"" +
           (se->dash.empty() ? "" : " stroke-dasharray=\"" + se->dash + "\"") + "/>";
      o += Text(lx + 30, y, se->label, "");
      y += 16;
    }
    for (const std::string& e : s.legend_extra) {
      o += Text(lx + 6, y, e, "");
      y += 16;
    }
    o += "</g>\n";
  }
  o += "</svg>";
  return o;
}

std::string BarChartSvg(const std::string& id, const std::string& title, const std::string& unit,
                        const std::vector<Bar>& bars, int width) {
  const double ml = 120, mr = 90, mt = 30, row = 22;
  const double height = mt + row * static_cast<double>(bars.size()) + 30;
  const double pw = width - ml - mr;
  double top = 0;
  for (const Bar& b : bars)
    if (std::isfinite(b.value)) top = std::max(top, b.value);
  if (top <= 0) top = 1;
  const double step = NiceStep(top, 4);
  const double hi = std::ceil(top / step) * step;
  std::string o = "<svg class=\"plot bars\" id=\"" + Escape(id) +
                  "\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(width) +
                  "\" height=\"" + Px(height) + "\" viewBox=\"0 0 " + std::to_string(width) + " " +
                  Px(height) + "\" role=\"img\" aria-label=\"" + Escape(title) + "\">\n";
  o += "<rect x=\"0\" y=\"0\" width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n";
  o += Text(12, 18, title, "font-size=\"14\" font-weight=\"600\"") + "\n";
  const double base = mt + row * static_cast<double>(bars.size());
  o += "<g stroke=\"#e3e3e3\">";
  std::string labels;
  for (double v = 0; v <= hi + 1e-9 * step; v += step) {
    const double x = ml + v / hi * pw;
    o += "<line x1=\"" + Px(x) + "\" y1=\"" + Px(mt - 4) + "\" x2=\"" + Px(x) + "\" y2=\"" +
         Px(base) + "\"/>";
    labels += Text(x, base + 14, TickLabel(v, step), "text-anchor=\"middle\"");
  }
  o += "</g>\n<g font-size=\"11\" fill=\"#444\">" + labels +
       Text(ml + pw / 2, base + 27, unit, "text-anchor=\"middle\"") + "</g>\n";
  for (size_t i = 0; i < bars.size(); ++i) {
    const Bar& b = bars[i];
    const double y = mt + row * static_cast<double>(i);
    const double w = std::isfinite(b.value) ? std::max(0.0, b.value) / hi * pw : 0;
    o += "<g class=\"bar\" data-label=\"" + Escape(b.label) + "\">";
    o += Text(ml - 6, y + 15, b.label, "text-anchor=\"end\" font-size=\"12\"");
    o += "<rect x=\"" + Px(ml) + "\" y=\"" + Px(y + 3) + "\" width=\"" + Px(std::max(w, 0.5)) +
         "\" height=\"" + Px(row - 6) + "\" fill=\"" + b.color + "\"><title>" +
         Escape(b.label + ": " + FormatNumber(b.value) + " " + unit) + "</title></rect>";
    o += Text(ml + w + 4, y + 15, b.text.empty() ? FormatNumber(b.value) : b.text,
              "font-size=\"11\" fill=\"#333\"");
    o += "</g>\n";
  }
  o += "</svg>";
  return o;
}

std::string ColorBarSvg(const std::string& id, const std::vector<std::string>& stops, double lo,
                        double hi, const std::string& unit, int width) {
  const std::string gid = Escape(id) + "-gradient";
  const double ml = 8, mr = 8, h = 40;
  const double pw = width - ml - mr;
  std::string o = "<svg class=\"colorbar\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" +
                  std::to_string(width) + "\" height=\"" + Px(h) + "\" viewBox=\"0 0 " +
                  std::to_string(width) + " " + Px(h) + "\"><defs><linearGradient id=\"" + gid +
                  "\" x1=\"0\" x2=\"1\" y1=\"0\" y2=\"0\">";
  for (size_t i = 0; i < stops.size(); ++i)
    o += "<stop offset=\"" +
         FormatNumber(static_cast<double>(i) / std::max<double>(1, stops.size() - 1), 3) +
         "\" stop-color=\"" + stops[i] + "\"/>";
  o += "</linearGradient></defs><rect x=\"" + Px(ml) + "\" y=\"2\" width=\"" + Px(pw) +
       "\" height=\"14\" fill=\"url(#" + gid +
       ")\" stroke=\"#999\"/><g font-size=\"11\" fill=\"#333\">";
  for (int k = 0; k <= 4; ++k) {
    const double x = ml + pw * k / 4.0;
    const std::string anchor = k == 0 ? "start" : k == 4 ? "end" : "middle";
    o += "<line x1=\"" + Px(x) + "\" y1=\"16\" x2=\"" + Px(x) + "\" y2=\"20\" stroke=\"#666\"/>";
    o += Text(x, 32, FormatNumber(lo + (hi - lo) * k / 4.0, 3) + (k == 4 ? " " + unit : ""),
              "text-anchor=\"" + anchor + "\"");
  }
  o += "</g></svg>";
  return o;
}

}  // namespace nsl::report
