// The tables and the HTML report of a results.json (runtime/eval.h). The same table model renders
// to Markdown (printed, results.md) and to HTML (report.html, with inline SVG charts).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "runtime/eval.h"
#include "sim/taxonomy_classes.h"

namespace fpc::runtime {

namespace {

struct Table {
  std::string title;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

std::string pct(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", 100 * v);
  return b;
}
std::string num(double v, const char* fmt = "%.2f") {
  char b[32];
  std::snprintf(b, sizeof b, fmt, v);
  return b;
}
std::string rate_ci(const nlohmann::json& r) {
  return pct(r["rate"]) + " [" + pct(r["ci95"][0]) + ", " + pct(r["ci95"][1]) + "]";
}
std::string signed_points(double v) {
  if (std::abs(v) < 5e-4) return "0.0";
  return (v > 0 ? "+" : "") + pct(v);
}

std::vector<std::string> config_order(const nlohmann::json& r) {
  std::vector<std::string> order;
  for (const auto& c : r["config_order"]) order.push_back(c);
  return order;
}

// The failure taxonomy's columns: every class, then "not classified" where some configuration has
// rows from before the taxonomy. Empty where no configuration counted failures (an older
// results.json).
std::vector<std::string> failure_columns(const nlohmann::json& r) {
  bool counted = false, unknown = false;
  for (const auto& name : config_order(r)) {
    const auto& c = r["configs"][name];
    if (!c.contains("failures")) continue;
    counted = true;
    unknown = unknown || c["failures"]["classes"].value(sim::kNotClassified, 0) > 0;
  }
  if (!counted) return {};
  std::vector<std::string> columns = sim::failure_class_names();
  if (unknown) columns.push_back(sim::kNotClassified);
  return columns;
}

Table failure_table(const nlohmann::json& r) {
  Table t{
      "What failed: each failed episode's class, from the sim's state (the first rule that holds, in this order: "
      "docs/manual/eval.md), failures and % of the configuration's failures",
      {"Configuration", "Failed"},
      {}};
  const std::vector<std::string> columns = failure_columns(r);
  t.header.insert(t.header.end(), columns.begin(), columns.end());
  for (const auto& name : config_order(r)) {
    const auto& c = r["configs"][name];
    if (!c.contains("failures")) continue;
    const int failed = c["failures"]["failed"].get<int>();
    std::vector<std::string> row{name, std::to_string(failed) + "/" + std::to_string(c["episodes"].get<int>())};
    for (const auto& k : columns) {
      const int n = c["failures"]["classes"].value(k, 0);
      row.push_back(n ? std::to_string(n) + " (" + num(100.0 * n / failed, "%.0f") + "%)" : "0");
    }
    t.rows.push_back(row);
  }
  return t;
}

std::vector<Table> tables(const nlohmann::json& r) {
  std::vector<Table> out;
  const auto order = config_order(r);
  const auto& tasks = r["options"]["tasks"];
  Table t3{"Grasp and Task success per task, % (paper Table 3 form)", {"Configuration"}, {}};
  for (const auto& task : tasks) {
    t3.header.push_back(task.get<std::string>() + " Grasp");
    t3.header.push_back(task.get<std::string>() + " Task");
  }
  t3.header.push_back("Average Task [95% CI]");
  for (const auto& name : order) {
    const auto& c = r["configs"][name];
    std::vector<std::string> row{name};
    for (const auto& task : tasks) {
      row.push_back(pct(c["tasks"][task.get<std::string>()]["grasp"]["rate"]));
      row.push_back(pct(c["tasks"][task.get<std::string>()]["task"]["rate"]));
    }
    row.push_back(rate_ci(c["average"]["task"]));
    t3.rows.push_back(row);
  }
  out.push_back(t3);
  if (!failure_columns(r).empty()) out.push_back(failure_table(r));

  Table t6{"Ablations: average task success, % (paper Table 7 form)",
           {"Configuration", "Task success [95% CI]", "Grasp success", "Paired difference vs fpc [95% CI]"},
           {}};
  for (const auto& name : order) {
    const auto& c = r["configs"][name];
    std::string diff = "-";
    const std::string key = "fpc vs " + name;
    if (r["comparisons"].contains(key) && !r["comparisons"][key].is_null()) {
      const auto& d = r["comparisons"][key];
      // Reported as config - fpc, so a worse ablation reads negative.
      diff = signed_points(-d["difference"].get<double>()) + " [" + signed_points(-d["ci95"][1].get<double>()) + ", " +
             signed_points(-d["ci95"][0].get<double>()) + "]";
    }
    if (name == "fpc") diff = "(reference)";
    t6.rows.push_back({name, rate_ci(c["average"]["task"]), pct(c["average"]["grasp"]["rate"]), diff});
  }
  out.push_back(t6);

  Table sup{"Supervisor and latency",
            {"Configuration", "Calls / episode", "Corrections / episode", "Yes", "No + correction", "No (bare)",
             "Malformed", "Failed", "Step latency ms (mean / p95)", "Keyframe latency ms (mean / p95)"},
            {}};
  for (const auto& name : order) {
    const auto& c = r["configs"][name];
    auto kind = [&](const char* k) { return std::to_string(c["answers"].value(k, 0)); };
    const auto& ln = c["latency"]["non_keyframe"];
    const auto& lk = c["latency"]["keyframe"];
    sup.rows.push_back({name, num(c["supervisor_calls_per_episode"]), num(c["corrections_per_episode"]), kind("yes"),
                        kind("no_correction"), kind("no_bare"), kind("malformed"), kind("failed"),
                        num(ln["mean_ms"], "%.1f") + " / " + num(ln["p95_ms"], "%.1f"),
                        lk["steps"].get<int>() ? num(lk["mean_ms"], "%.1f") + " / " + num(lk["p95_ms"], "%.1f") : "-"});
  }
  out.push_back(sup);

  // Only where a configuration ran one of fpc's added triggers, or a correction that lasts (its
  // column then: the gripper trigger's Nos committed, the after-grasp trigger's regrasped): the
  // paper's alone is the table above.
  Table by_trigger{"Supervisor calls per trigger (gripper: the paper's; the others are fpc's)",
                   {"Configuration", "Trigger", "Calls / episode", "Nos / episode", "Corrections / episode"},
                   {}};
  bool added = false, lasting = false;
  for (const auto& name : order) {
    const auto& c = r["configs"][name];
    lasting = lasting || c.value("regrasp", false) || c.value("commit", false);
  }
  if (lasting) by_trigger.header.push_back("Regrasps or commits / episode");
  for (const auto& name : order) {
    const auto& c = r["configs"][name];
    if (!c.contains("calls_by_trigger") || !c.contains("triggers")) continue;
    added = added || c["triggers"].size() > 1 || lasting;
    for (const auto& trigger : c["triggers"]) {
      const std::string t = trigger.get<std::string>();
      const auto& n = c["calls_by_trigger"].value(t, nlohmann::json::object());
      if (n.empty()) continue;
      by_trigger.rows.push_back(
          {name, t, num(n["calls_per_episode"]), num(n["nos_per_episode"]), num(n["corrections_per_episode"])});
      if (!lasting) continue;
      const char* key = t == "gripper" && c.value("commit", false)        ? "commits_per_episode"
                        : t == "after-grasp" && c.value("regrasp", false) ? "regrasps_per_episode"
                                                                          : nullptr;
      by_trigger.rows.back().push_back(key ? num(c[key]) : "-");
    }
  }
  if (added) out.push_back(by_trigger);

  Table close{"First gripper close in the block tasks (where grasps fail)",
              {"Configuration", "Episodes", "Closed", "On the named block, %", "There: median xy offset cm",
               "There: median z offset cm"},
              {}};
  for (const auto& name : order) {
    const auto& f = r["configs"][name]["first_close"];
    if (f.is_null() || f["episodes"].get<int>() == 0) continue;
    const int n = f["episodes"].get<int>(), on = f["on_target"].get<int>();
    auto cm = [&](const nlohmann::json& v) {
      return v.is_null() ? std::string("-") : num(100 * v.get<double>(), "%.1f");
    };
    close.rows.push_back({name, std::to_string(n), std::to_string(f["closed"].get<int>()), num(100.0 * on / n, "%.1f"),
                          cm(f["median_xy_offset_m"]), cm(f["median_z_offset_m"])});
  }
  if (!close.rows.empty()) out.push_back(close);

  if (r.contains("cross_platform") && r["cross_platform"].is_object()) {
    const auto& x = r["cross_platform"];
    std::string seen;
    for (const auto& f : x["families_seen"]) seen += (seen.empty() ? "" : ", ") + f.get<std::string>();
    Table cross{
        "Supervisor cross-platform capability: task success, % (paper Fig. 7 form; fpc+cross's supervisor "
        "was trained on " +
            seen + " only)",
        {"Task", "In fpc+cross's training", "no-supervisor", "fpc (trained on every family)", "fpc+cross"},
        {}};
    for (const auto& row : x["tasks"])
      cross.rows.push_back({row["task"], row["seen"].get<bool>() ? "seen" : "unseen", rate_ci(row["no-supervisor"]),
                            rate_ci(row["fpc"]), rate_ci(row["fpc+cross"])});
    out.push_back(cross);
  }
  return out;
}

std::vector<std::string> findings(const nlohmann::json& r) {
  std::vector<std::string> lines;
  for (const auto& [key, d] : r["comparisons"].items()) {
    if (d.is_null() || (key != "fpc vs no-supervisor" && key != "fpc+perturb vs no-supervisor+perturb")) continue;
    lines.push_back(key + ": " + signed_points(d["difference"]) + " points of task success [95% CI " +
                    signed_points(d["ci95"][0]) + ", " + signed_points(d["ci95"][1]) + "], " +
                    std::to_string(d["a_only"].get<int>()) + " trials won, " + std::to_string(d["b_only"].get<int>()) +
                    " lost, over " + std::to_string(d["pairs"].get<int>()) + " paired trials");
  }
  if (r.contains("not_applicable"))
    for (const auto& [name, why] : r["not_applicable"].items())
      lines.push_back(name + ": not applicable, not run (" + why.get<std::string>() + ")");
  if (r.contains("cross_platform") && r["cross_platform"].is_object() && r["cross_platform"].contains("unseen"))
    for (const auto& [key, d] : r["cross_platform"]["unseen"].items())
      if (!d.is_null())
        lines.push_back("cross-platform, on the task families its supervisor never saw: " + key + " " +
                        signed_points(d["difference"]) + " points [95% CI " + signed_points(d["ci95"][0]) + ", " +
                        signed_points(d["ci95"][1]) + "] over " + std::to_string(d["pairs"].get<int>()) +
                        " paired trials");
  double observe = 0, most = 0, step = 0;
  int timed = 0;
  for (const auto& name : config_order(r)) {
    const auto& cost = r["configs"][name]["latency"].value("failure_taxonomy", nlohmann::json());
    if (!cost.is_object()) continue;
    const int n = cost["episodes"].get<int>();
    observe += n * cost["observe_ms"].get<double>();
    step += n * cost["step_ms"].get<double>();
    most = std::max(most, cost["observe_ms_max"].get<double>());
    timed += n;
  }
  if (timed > 0)
    lines.push_back("the failure taxonomy's observer took " + num(observe / timed, "%.4f") + " ms a step on average (" +
                    num(step > 0 ? 100 * observe / step : 0.0, "%.3f") + "% of a step's " + num(step / timed, "%.1f") +
                    " ms; at most " + num(most, "%.4f") + " in an episode; " + std::to_string(timed) +
                    " episodes timed)");
  if (r.contains("disturbance_drop"))
    lines.push_back("drop under motion disturbance: " + pct(r["disturbance_drop"]["no-supervisor"]) +
                    " points without the supervisor, " + pct(r["disturbance_drop"]["fpc"]) + " points with FPC");
  return lines;
}

std::string escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else if (c == '"')
      o += "&quot;";
    else
      o += c;
  }
  return o;
}

// A chart's frame: the SVG element, its title, four grid lines from 0 to max_value with their
// ticks (tick(v)) and the vertical axis's unit; bars then go between x = left and bars_width.
void chart_frame(std::ostringstream& s, const std::string& title, const std::string& unit, int width, int bars_width,
                 int left, int top, int height, double max_value, const std::function<std::string(double)>& tick) {
  s << "<svg xmlns='http://www.w3.org/2000/svg' width='" << width << "' height='" << top + height + 90
    << "' font-family='sans-serif' font-size='11'>";
  s << "<text x='8' y='16' font-size='13' font-weight='bold'>" << escape(title) << "</text>";
  auto y = [&](double v) { return top + height - v / max_value * height; };
  for (int i = 0; i <= 4; ++i) {
    const double v = max_value * i / 4;
    s << "<line x1='" << left << "' x2='" << bars_width - 10 << "' y1='" << y(v) << "' y2='" << y(v)
      << "' stroke='#ddd'/><text x='" << left - 6 << "' y='" << y(v) + 4 << "' text-anchor='end'>" << tick(v)
      << "</text>";
  }
  s << "<text x='12' y='" << top + height / 2 << "' transform='rotate(-90 12 " << top + height / 2
    << ")' text-anchor='middle'>" << escape(unit) << "</text>";
}

// Bars with 95% error bars, one per configuration (value and interval in [0, 1]).
std::string bar_chart(const std::string& title, const std::vector<std::string>& labels,
                      const std::vector<double>& values, const std::vector<std::pair<double, double>>& ci,
                      double max_value, const std::string& unit, bool percent) {
  const int bar = 46, gap = 22, left = 50, top = 30, height = 220;
  // As wide as the bars, or as the title (13 px bold sans-serif: at most ~7.6 px a character), so
  // that no title is cut at the chart's edge.
  const int bars_width = left + static_cast<int>(labels.size()) * (bar + gap) + 20;
  const int width = std::max(bars_width, 8 + static_cast<int>(title.size() * 7.6) + 8);
  std::ostringstream s;
  chart_frame(s, title, unit, width, bars_width, left, top, height, max_value,
              [&](double v) { return percent ? pct(v) : num(v, "%.3g"); });
  auto y = [&](double v) { return top + height - v / max_value * height; };
  for (std::size_t i = 0; i < labels.size(); ++i) {
    const double x = left + gap / 2.0 + static_cast<double>(i) * (bar + gap);
    const double v = std::isfinite(values[i]) ? values[i] : 0;
    s << "<rect x='" << x << "' y='" << y(v) << "' width='" << bar << "' height='" << top + height - y(v) << "' fill='"
      << (labels[i].rfind("fpc", 0) == 0 ? "#2b6cb0" : "#a0aec0") << "'/>";
    if (i < ci.size()) {
      const double cx = x + bar / 2.0;
      s << "<line x1='" << cx << "' x2='" << cx << "' y1='" << y(ci[i].first) << "' y2='" << y(ci[i].second)
        << "' stroke='#222' stroke-width='1.5'/>";
      for (double e : {ci[i].first, ci[i].second})
        s << "<line x1='" << cx - 6 << "' x2='" << cx + 6 << "' y1='" << y(e) << "' y2='" << y(e)
          << "' stroke='#222' stroke-width='1.5'/>";
    }
    s << "<text x='" << x + bar / 2.0 << "' y='" << y(v) - 4 << "' text-anchor='middle'>"
      << (percent ? pct(v) : num(v, "%.1f")) << "</text>";
    s << "<text x='" << x + bar / 2.0 << "' y='" << top + height + 14 << "' text-anchor='end' transform='rotate(-35 "
      << x + bar / 2.0 << " " << top + height + 14 << ")'>" << escape(labels[i]) << "</text>";
  }
  s << "</svg>";
  return s.str();
}

// Each configuration's failed episodes as a stacked bar, a colour a class (the "What failed"
// table's picture), in bar_chart's frame.
std::string failure_chart(const nlohmann::json& r) {
  const std::vector<std::string> columns = failure_columns(r), order = config_order(r);
  static const char* colours[] = {"#2b6cb0", "#dd6b20", "#38a169", "#e53e3e",
                                  "#805ad5", "#d69e2e", "#319795", "#718096"};
  const int bar = 46, gap = 22, left = 50, top = 30, height = 220, legend = 170;
  std::vector<std::string> labels;
  int most = 0;
  for (const auto& name : order)
    if (r["configs"][name].contains("failures")) {
      labels.push_back(name);
      most = std::max(most, r["configs"][name]["failures"]["failed"].get<int>());
    }
  const double max_value = std::max(4, (most + 3) / 4 * 4);
  const std::string title = "What failed (failed episodes, by class)";
  const int bars_width = left + static_cast<int>(labels.size()) * (bar + gap) + 20;
  const int width = std::max(bars_width + legend, 8 + static_cast<int>(title.size() * 7.6) + 8);
  std::ostringstream s;
  chart_frame(s, title, "failed episodes", width, bars_width, left, top, height, max_value,
              [](double v) { return num(v, "%.0f"); });
  auto y = [&](double v) { return top + height - v / max_value * height; };
  auto fill = [&](std::size_t k) {
    return columns[k] == sim::kNotClassified ? std::string("#e2e8f0") : std::string(colours[k % 8]);
  };
  for (std::size_t i = 0; i < labels.size(); ++i) {
    const auto& f = r["configs"][labels[i]]["failures"];
    const double x = left + gap / 2.0 + static_cast<double>(i) * (bar + gap);
    double base = 0;
    for (std::size_t k = 0; k < columns.size(); ++k) {
      const int n = f["classes"].value(columns[k], 0);
      if (n == 0) continue;
      s << "<rect x='" << x << "' y='" << y(base + n) << "' width='" << bar << "' height='" << y(base) - y(base + n)
        << "' fill='" << fill(k) << "' stroke='#fff'><title>" << escape(labels[i] + ", " + columns[k] + ": ") << n
        << "</title></rect>";
      base += n;
    }
    s << "<text x='" << x + bar / 2.0 << "' y='" << y(base) - 4 << "' text-anchor='middle'>" << base << "</text>";
    s << "<text x='" << x + bar / 2.0 << "' y='" << top + height + 14 << "' text-anchor='end' transform='rotate(-35 "
      << x + bar / 2.0 << " " << top + height + 14 << ")'>" << escape(labels[i]) << "</text>";
  }
  for (std::size_t k = 0; k < columns.size(); ++k) {
    const double ly = top + 8 + 16.0 * static_cast<double>(columns.size() - 1 - k);  // stacked as the bars are
    s << "<rect x='" << bars_width << "' y='" << ly - 9 << "' width='10' height='10' fill='" << fill(k)
      << "'/><text x='" << bars_width + 14 << "' y='" << ly << "'>" << escape(columns[k]) << "</text>";
  }
  s << "</svg>";
  return s.str();
}

void write_markdown(std::ostringstream& s, const Table& t) {
  s << "### " << t.title << "\n\n|";
  for (const auto& h : t.header) s << ' ' << h << " |";
  s << "\n|";
  for (std::size_t i = 0; i < t.header.size(); ++i) s << (i ? " ---: |" : " --- |");
  s << '\n';
  for (const auto& row : t.rows) {
    s << '|';
    for (const auto& cell : row) s << ' ' << cell << " |";
    s << '\n';
  }
  s << '\n';
}

std::string difference_ci(const nlohmann::json& d) {
  return signed_points(d["difference"]) + " [" + signed_points(d["ci95"][0]) + ", " + signed_points(d["ci95"][1]) + "]";
}

}  // namespace

std::string results_markdown(const nlohmann::json& r) {
  std::ostringstream s;
  for (const Table& t : tables(r)) write_markdown(s, t);
  for (const auto& line : findings(r)) s << "- " << line << '\n';
  return s.str();
}

std::string compare_markdown(const nlohmann::json& c) {
  std::ostringstream s;
  if (!c["pairs"].empty()) {
    Table t{"Paired comparisons, pooled across runs",
            {"A", "B", "A %", "B %", "A - B, points [95% CI]", "won / lost", "pairs"},
            {}};
    auto counts = [](const nlohmann::json& d) {
      return std::to_string(d["a_only"].get<int>()) + " / " + std::to_string(d["b_only"].get<int>());
    };
    for (const auto& d : c["pairs"])
      t.rows.push_back({d["a"], d["b"], pct(d["a_rate"]), pct(d["b_rate"]), difference_ci(d), counts(d),
                        std::to_string(d["pairs"].get<int>())});
    const auto& p = c["pooled"];
    t.rows.push_back(
        {"**pooled**", "", "", "", "**" + difference_ci(p) + "**", counts(p), std::to_string(p["pairs"].get<int>())});
    write_markdown(s, t);
  }
  if (c.contains("disturbance_drop")) {
    const auto& d = c["disturbance_drop"];
    s << "- drop under motion disturbance over " << d["trials"] << " trials: " << pct(d["no-supervisor"])
      << " points without the supervisor, " << pct(d["fpc"]) << " points with FPC";
    if (!d["ratio"].is_null()) {
      s << "; ratio " << num(d["ratio"]);
      if (d.contains("ratio_ci95"))
        s << " [" << num(d["ratio_ci95"][0]) << ", " << num(d["ratio_ci95"][1]) << "] (bootstrap over trials)";
    }
    s << '\n';
  }
  return s.str();
}

std::string results_html(const nlohmann::json& r) {
  std::ostringstream s;
  const auto order = config_order(r);
  s << "<!DOCTYPE html><html><head><meta charset='utf-8'><title>fpc eval report</title><style>"
       "body{font-family:sans-serif;margin:24px;color:#1a202c;max-width:1400px}"
       "table{border-collapse:collapse;margin:8px 0 20px}td,th{border:1px solid #cbd5e0;padding:4px 8px;"
       "text-align:right}th{background:#edf2f7}td:first-child,th:first-child{text-align:left}"
       ".charts{display:flex;flex-wrap:wrap;gap:24px}img{max-width:100%;border:1px solid #cbd5e0}"
       "</style></head><body>";
  s << "<h1>fpc eval report</h1><p>Policy <code>" << escape(r["options"]["policy"].get<std::string>())
    << "</code>, supervisor <code>" << escape(r["options"]["supervisor"].get<std::string>()) << "</code>, "
    << r["options"]["trials"] << " trials per task and configuration (scene seeds from " << r["options"]["seed"]
    << ", shared across configurations), correction mode " << escape(r["options"]["correction_mode"].get<std::string>())
    << ", motion disturbance " << num(r["options"]["perturb"]["min"], "%.3g") << "-"
    << num(r["options"]["perturb"]["max"], "%.3g") << " m on +perturb configurations.</p><ul>";
  for (const auto& line : findings(r)) s << "<li>" << escape(line) << "</li>";
  s << "</ul><div class='charts'>";
  std::vector<double> values, lat_step, lat_key;
  std::vector<std::pair<double, double>> ci;
  for (const auto& name : order) {
    const auto& c = r["configs"][name];
    values.push_back(c["average"]["task"]["rate"]);
    ci.push_back({c["average"]["task"]["ci95"][0], c["average"]["task"]["ci95"][1]});
    lat_step.push_back(c["latency"]["non_keyframe"]["mean_ms"]);
    lat_key.push_back(c["latency"]["keyframe"]["mean_ms"]);
  }
  s << bar_chart("Average task success (95% CI)", order, values, ci, 1.0, "task success %", true);
  for (const auto& task : r["options"]["tasks"]) {
    std::vector<double> v;
    std::vector<std::pair<double, double>> tci;
    for (const auto& name : order) {
      const auto& t = r["configs"][name]["tasks"][task.get<std::string>()]["task"];
      v.push_back(t["rate"]);
      tci.push_back({t["ci95"][0], t["ci95"][1]});
    }
    s << bar_chart(task.get<std::string>() + ": task success (95% CI)", order, v, tci, 1.0, "task success %", true);
  }
  double max_lat = 1;
  for (double v : lat_step) max_lat = std::max(max_lat, v);
  for (double v : lat_key) max_lat = std::max(max_lat, v);
  max_lat = std::ceil(max_lat / 10) * 10;
  if (!failure_columns(r).empty()) s << failure_chart(r);
  s << bar_chart("Mean step latency, non-keyframe steps (ms)", order, lat_step, {}, max_lat, "ms", false);
  s << bar_chart("Mean step latency, keyframe steps (ms)", order, lat_key, {}, max_lat, "ms", false);
  s << "</div>";
  for (const Table& t : tables(r)) {
    s << "<h2>" << escape(t.title) << "</h2><table><tr>";
    for (const auto& h : t.header) s << "<th>" << escape(h) << "</th>";
    s << "</tr>";
    for (const auto& row : t.rows) {
      s << "<tr>";
      for (const auto& cell : row) s << "<td>" << escape(cell) << "</td>";
      s << "</tr>";
    }
    s << "</table>";
  }
  if (!r["sheets"].empty()) {
    s << "<h2>Episodes (third-person camera, 8 frames from start to end)</h2>";
    for (const auto& sh : r["sheets"])
      s << "<h3>" << escape(sh["title"].get<std::string>()) << "</h3><img src='"
        << escape(sh["file"].get<std::string>()) << "' alt='contact sheet'>";
  }
  s << "<p>Files: results.json, results.md, episodes.csv, episodes.jsonl.</p></body></html>\n";
  return s.str();
}

}  // namespace fpc::runtime
