// i2p-promplot: draws the Grafana dashboard's panels from a real Prometheus, for places without Grafana (the
// README's picture is made with it). Each panel's expressions go to Prometheus's query_range API; each series
// is drawn as a line in the panel's box, in the dashboard's layout order, two panels per row. With --csv it
// plots a CSV's columns over time instead (tools/soak.sh's RSS and open files).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "i2p/tools/http.hpp"

namespace {

// Grafana's "{{label}}" legend templates.
std::string legend(std::string format, const nlohmann::json& labels) {
  for (auto it = labels.begin(); it != labels.end(); ++it) {
    const std::string key = "{{" + it.key() + "}}";
    for (size_t p; (p = format.find(key)) != std::string::npos;)
      format.replace(p, key.size(), it.value().get<std::string>());
  }
  return format;
}

std::string human(double v, const std::string& unit) {
  char buf[32];
  if (unit == "s") {
    if (std::abs(v) < 1)
      std::snprintf(buf, sizeof buf, "%.2f ms", v * 1e3);
    else
      std::snprintf(buf, sizeof buf, "%.2f s", v);
  } else if (unit == "bytes") {
    std::snprintf(buf, sizeof buf, "%.1f MiB", v / (1 << 20));
  } else if (unit == "percentunit") {
    std::snprintf(buf, sizeof buf, "%.0f %%", v * 100);
  } else {
    std::snprintf(buf, sizeof buf, "%.3g", v);
  }
  return buf;
}

struct Series {
  std::string name;
  std::vector<std::pair<double, double>> points;  // (time in s, value)
};

const cv::Scalar kPalette[] = {{80, 200, 115}, {230, 190, 70},  {70, 120, 235},  {210, 110, 190},
                               {90, 210, 230}, {160, 160, 240}, {120, 230, 200}, {60, 170, 250}};

// Writes the picture (drawn in RGB) as a PNG; the exit status.
int write_png(const cv::Mat& img, const std::string& out, int panels) {
  cv::Mat bgr;
  cv::cvtColor(img, bgr, cv::COLOR_RGB2BGR);
  if (!cv::imwrite(out, bgr)) {
    std::cerr << "i2p-promplot: could not write " << out << "\n";
    return 1;
  }
  std::cout << "wrote " << out << " (" << panels << " panels)\n";
  return 0;
}

// One panel of pw x ph pixels at (x0, y0): title, three value lines in `unit`, each series as a line over the
// time window [t0, t0 + range_s].
void draw_panel(cv::Mat& img, int x0, int y0, int pw, int ph, const std::string& title,
                const std::string& unit, const std::vector<Series>& series, double t0, double range_s) {
  const cv::Rect box(x0 + 60, y0 + 30, pw - 80, ph - 80);
  cv::rectangle(img, cv::Rect(x0 + 6, y0 + 4, pw - 12, ph - 8), cv::Scalar(40, 38, 36), cv::FILLED);
  cv::putText(img, title, cv::Point(x0 + 14, y0 + 22), cv::FONT_HERSHEY_SIMPLEX, 0.5,
              cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
  cv::rectangle(img, box, cv::Scalar(70, 70, 70), 1);
  if (series.empty()) {
    cv::putText(img, "no data", cv::Point(box.x + box.width / 2 - 30, box.y + box.height / 2),
                cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(150, 150, 150), 1, cv::LINE_AA);
    return;
  }
  double lo = std::numeric_limits<double>::max(), hi = std::numeric_limits<double>::lowest();
  for (const auto& s : series)
    for (const auto& [t, v] : s.points) lo = std::min(lo, v), hi = std::max(hi, v);
  lo = std::min(lo, 0.0);
  if (hi - lo < 1e-12) hi = lo + 1;
  for (int k = 0; k <= 2; ++k) {
    const double v = lo + (hi - lo) * k / 2;
    const int y = box.y + box.height - static_cast<int>(box.height * k / 2.0);
    cv::line(img, {box.x, y}, {box.x + box.width, y}, cv::Scalar(55, 55, 55), 1);
    cv::putText(img, human(v, unit), cv::Point(x0 + 4, y + 4), cv::FONT_HERSHEY_SIMPLEX, 0.33,
                cv::Scalar(170, 170, 170), 1, cv::LINE_AA);
  }
  const size_t shown = std::min<size_t>(series.size(), 8);
  for (size_t i = 0; i < shown; ++i) {
    const auto& s = series[i];
    std::vector<cv::Point> pts;
    for (const auto& [t, v] : s.points)
      pts.emplace_back(box.x + static_cast<int>((t - t0) / range_s * box.width),
                       box.y + box.height - static_cast<int>((v - lo) / (hi - lo) * box.height));
    cv::polylines(img, pts, false, kPalette[i % 8], 2, cv::LINE_AA);
    cv::putText(img, s.name,
                cv::Point(box.x + static_cast<int>(i % 4) * (box.width / 4),
                          box.y + box.height + 18 + 14 * static_cast<int>(i / 4)),
                cv::FONT_HERSHEY_SIMPLEX, 0.36, kPalette[i % 8], 1, cv::LINE_AA);
  }
}

// --csv: a header `t_s,<name>[_unit],...` then rows of numbers; one panel per column over t_s. A column name
// ending in _mib is drawn in MiB.
int plot_csv(const std::string& path, const std::string& title, const std::string& out) {
  std::ifstream f(path);
  std::string line;
  if (!std::getline(f, line)) {
    std::cerr << "i2p-promplot: " << path << ": empty or unreadable\n";
    return 1;
  }
  std::vector<std::string> names;
  for (std::stringstream h(line); std::getline(h, line, ',');) names.push_back(line);
  if (names.size() < 2 || names[0] != "t_s") {
    std::cerr << "i2p-promplot: " << path << ": the header must start with t_s and name one column more\n";
    return 1;
  }
  std::vector<Series> columns(names.size() - 1);
  double t_max = 0;
  for (int row = 2; std::getline(f, line); ++row) {
    std::vector<double> v;
    for (std::stringstream r(line); std::getline(r, line, ',');)
      v.push_back(std::strtod(line.c_str(), nullptr));
    if (v.size() != names.size()) {
      std::cerr << "i2p-promplot: " << path << ":" << row << ": " << v.size() << " values, expected "
                << names.size() << "\n";
      return 1;
    }
    t_max = std::max(t_max, v[0]);
    for (size_t c = 1; c < v.size(); ++c) columns[c - 1].points.push_back({v[0], v[c]});
  }
  const int pw = 620, ph = 250, cols = 2;
  const int n = static_cast<int>(columns.size());
  cv::Mat img(((n + 1) / 2) * ph + 40, cols * pw, CV_8UC3, cv::Scalar(24, 22, 20));
  cv::putText(img, title + "  (" + std::to_string(static_cast<int>(t_max)) + " s)", cv::Point(12, 27),
              cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  for (int i = 0; i < n; ++i) {
    const std::string& name = names[static_cast<size_t>(i) + 1];
    const bool mib = name.size() > 4 && name.compare(name.size() - 4, 4, "_mib") == 0;
    columns[static_cast<size_t>(i)].name = name;
    if (mib)
      for (auto& [t, v] : columns[static_cast<size_t>(i)].points) v *= 1 << 20;
    draw_panel(img, (i % cols) * pw, 40 + (i / cols) * ph, pw, ph, name + " over t_s", mib ? "bytes" : "none",
               {columns[static_cast<size_t>(i)]}, 0, std::max(t_max, 1.0));
  }
  return write_png(img, out, n);
}

}  // namespace

int main(int argc, char** argv) {
  std::string prometheus = "127.0.0.1:9090", dashboard_path, out = "dashboard.png", csv, title = "i2p";
  double range_s = 600, step_s = 5;
  CLI::App app{"i2p-promplot: the dashboard's panels plotted from Prometheus"};
  app.add_option("--prometheus", prometheus, "host:port of Prometheus (IPv4)")->capture_default_str();
  auto* dash_opt = app.add_option("--dashboard", dashboard_path, "Grafana dashboard JSON");
  auto* csv_opt =
      app.add_option("--csv", csv, "Instead: plot each column of this CSV (header t_s,...) over t_s");
  dash_opt->excludes(csv_opt);
  app.add_option("--title", title, "Title of the --csv picture")->capture_default_str();
  app.add_option("--out", out, "PNG to write")->capture_default_str();
  app.add_option("--range-s", range_s, "Seconds of history up to now")->capture_default_str();
  app.add_option("--step-s", step_s, "Resolution (seconds)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (!csv.empty()) return plot_csv(csv, title, out);
  if (dashboard_path.empty()) {
    std::cerr << "i2p-promplot: --dashboard FILE or --csv FILE is required\n";
    return 2;
  }
  const auto colon = prometheus.rfind(':');
  const std::string host = prometheus.substr(0, colon);
  const int port = std::stoi(prometheus.substr(colon + 1));
  std::ifstream f(dashboard_path);
  const auto dash = nlohmann::json::parse(f);

  const double now =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  const int pw = 620, ph = 250, cols = 2;
  const int n = static_cast<int>(dash["panels"].size());
  cv::Mat img(((n + 1) / 2) * ph + 40, cols * pw, CV_8UC3, cv::Scalar(24, 22, 20));
  cv::putText(
      img,
      dash["title"].get<std::string>() + "  (from Prometheus, last " + std::to_string(int(range_s)) + " s)",
      cv::Point(12, 27), cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  int index = 0;
  for (const auto& panel : dash["panels"]) {
    const int x0 = (index % cols) * pw, y0 = 40 + (index / cols) * ph;
    ++index;
    const std::string unit = panel["fieldConfig"]["defaults"].value("unit", "none");
    std::vector<Series> series;
    for (const auto& t : panel["targets"]) {
      char q[128];
      std::snprintf(q, sizeof q, "&start=%.0f&end=%.0f&step=%.0f", now - range_s, now, step_s);
      const std::string body = i2p::tools::http_get(
          host, port,
          "/api/v1/query_range?query=" + i2p::tools::url_encode(t["expr"].get<std::string>()) + q);
      if (body.empty()) {
        std::cerr << "i2p-promplot: no answer from " << prometheus << "\n";
        return 1;
      }
      const auto j = nlohmann::json::parse(body);
      for (const auto& r : j["data"]["result"]) {
        Series s;
        s.name = legend(t.value("legendFormat", ""), r["metric"]);
        for (const auto& v : r["values"]) {
          const double val = std::stod(v[1].get<std::string>());
          if (std::isfinite(val)) s.points.push_back({v[0].get<double>(), val});
        }
        if (!s.points.empty()) series.push_back(std::move(s));
      }
    }
    draw_panel(img, x0, y0, pw, ph, panel["title"].get<std::string>(), unit, series, now - range_s, range_s);
  }
  return write_png(img, out, n);
}
