#include "data/preview.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "core/atomic_file.h"

namespace fpc {

namespace {

namespace fs = std::filesystem;

std::string base64(const std::string& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(in[i]) << 16) | (static_cast<unsigned char>(in[i + 1]) << 8) |
                       static_cast<unsigned char>(in[i + 2]);
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += t[(v >> 6) & 63];
    out += t[v & 63];
  }
  if (i < in.size()) {
    unsigned v = static_cast<unsigned char>(in[i]) << 16;
    if (i + 1 < in.size()) v |= static_cast<unsigned char>(in[i + 1]) << 8;
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += i + 1 < in.size() ? t[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&':
        o += "&amp;";
        break;
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

// "No. Move down. Small. Rotate clockwise. Small." -> lines "No.", "down S", "cw S" (fits a thumbnail).
std::vector<std::string> short_answer(const std::string& answer) {
  std::vector<std::string> lines;
  std::istringstream in(answer);
  std::string word, verb;
  in >> word;
  lines.push_back(word);
  while (in >> verb) {
    std::string dir, mag;
    in >> dir >> mag;
    if (!dir.empty() && dir.back() == '.') dir.pop_back();
    lines.push_back(dir + " " + (mag.empty() ? "" : mag.substr(0, 1)));
  }
  return lines;
}

}  // namespace

void write_failure_preview(const std::string& out_dir, int max_windows) {
  struct Frame {
    std::string image, answer;
    int step, keyframe;
  };
  std::vector<std::pair<std::string, std::vector<Frame>>> windows;  // (title, frames)
  std::map<std::string, int> counts;
  // The answer distribution is in stats.json (gen-data, sim failures and merge write it): then
  // only the first windows' lines are read, not the whole file.
  bool counted = false;
  try {
    const auto stats = nlohmann::json::parse(read_file((fs::path(out_dir) / "stats.json").string()));
    if (stats.contains("answers") && stats["answers"].is_object()) {
      for (const auto& [answer, n] : stats["answers"].items()) counts[answer] = n.get<int>();
      counted = true;
    }
  } catch (const std::exception&) {
  }
  std::ifstream in(fs::path(out_dir) / "fpc_failure.jsonl");
  std::string line;
  std::string current;
  while (std::getline(in, line)) {
    const auto r = nlohmann::json::parse(line);
    const bool sharegpt = r.contains("messages");
    const std::string answer = sharegpt ? r["messages"][1]["content"] : r["conversations"][1]["value"];
    const std::string image = sharegpt ? r["images"][0] : r["image"];
    const auto& m = r["meta"];
    if (!counted) counts[answer]++;
    const std::string key = m["dataset"].get<std::string>() + " ep " + std::to_string(m["episode"].get<long>()) + " " +
                            m["event"].get<std::string>() + " at t=" + std::to_string(m["keyframe"].get<int>());
    if (key != current) {
      current = key;
      if (static_cast<int>(windows.size()) >= max_windows) {
        if (counted) break;  // every window is complete and the answers are counted
        continue;
      }
      windows.push_back({key, {}});
    } else if (windows.empty() || windows.back().first != key) {
      continue;
    }
    windows.back().second.push_back({image, answer, m["step"].get<int>(), m["keyframe"].get<int>()});
  }

  const int thumb = 96, label_h = 78, col_w = thumb + 8, title_h = 18, row_h = title_h + thumb + label_h + 10;
  int cols = 0;
  for (const auto& w : windows) cols = std::max(cols, static_cast<int>(w.second.size()));
  const int sheet_w = std::max(2, cols) * col_w * 2 + 20;  // two windows per row
  const int sheet_rows = (static_cast<int>(windows.size()) + 1) / 2;
  std::vector<std::pair<std::string, int>> bars(counts.begin(), counts.end());
  std::sort(bars.begin(), bars.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  if (bars.size() > 12) bars.resize(12);
  const int chart_top = 40 + sheet_rows * row_h + 20, bar_h = 18;
  const int height = chart_top + 30 + static_cast<int>(bars.size()) * (bar_h + 6) + 20;
  const int width = std::max(sheet_w, 900);

  std::ostringstream svg;
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" xmlns:xlink=\"http://www.w3.org/1999/xlink\" width=\"" << width
      << "\" height=\"" << height << "\" font-family=\"sans-serif\" font-size=\"11\">\n";
  svg << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg << "<text x=\"10\" y=\"24\" font-size=\"16\" font-weight=\"bold\">fpc failure dataset: keyframe windows "
         "(outlined: "
         "the keyframe) and their answers</text>\n";
  for (std::size_t w = 0; w < windows.size(); ++w) {
    const int x0 = 10 + static_cast<int>(w % 2) * (sheet_w / 2), y0 = 40 + static_cast<int>(w / 2) * row_h;
    svg << "<text x=\"" << x0 << "\" y=\"" << y0 + 13 << "\" font-weight=\"bold\">" << xml_escape(windows[w].first)
        << "</text>\n";
    for (std::size_t f = 0; f < windows[w].second.size(); ++f) {
      const Frame& fr = windows[w].second[f];
      const int x = x0 + static_cast<int>(f) * col_w, y = y0 + title_h;
      const std::string bytes = read_file((fs::path(out_dir) / fr.image).string());
      const std::string mime = fr.image.size() > 4 && fr.image.substr(fr.image.size() - 4) == ".png" ? "png" : "jpeg";
      svg << "<image x=\"" << x << "\" y=\"" << y << "\" width=\"" << thumb << "\" height=\"" << thumb
          << "\" xlink:href=\"data:image/" << mime << ";base64," << base64(bytes) << "\"/>\n";
      const bool yes = fr.answer.rfind("Yes", 0) == 0;
      if (fr.step == fr.keyframe)
        svg << "<rect x=\"" << x - 2 << "\" y=\"" << y - 2 << "\" width=\"" << thumb + 4 << "\" height=\"" << thumb + 4
            << "\" fill=\"none\" stroke=\"#1f77b4\" stroke-width=\"3\"/>\n";
      int ly = y + thumb + 13;
      svg << "<text x=\"" << x << "\" y=\"" << ly << "\">t=" << fr.step << "</text>\n";
      for (const std::string& l : short_answer(fr.answer)) {
        ly += 12;
        svg << "<text x=\"" << x << "\" y=\"" << ly << "\" fill=\"" << (yes ? "#2ca02c" : "#d62728") << "\">"
            << xml_escape(l) << "</text>\n";
      }
    }
  }
  svg << "<text x=\"10\" y=\"" << chart_top + 14 << "\" font-size=\"14\" font-weight=\"bold\">answers (top "
      << bars.size() << " of " << counts.size() << " distinct)</text>\n";
  const int max_count = bars.empty() ? 1 : bars.front().second;
  for (std::size_t b = 0; b < bars.size(); ++b) {
    const int y = chart_top + 26 + static_cast<int>(b) * (bar_h + 6);
    const int w = std::max(1, bars[b].second * 360 / max_count);
    const bool yes = bars[b].first.rfind("Yes", 0) == 0;
    svg << "<rect x=\"10\" y=\"" << y << "\" width=\"" << w << "\" height=\"" << bar_h << "\" fill=\""
        << (yes ? "#2ca02c" : "#d62728") << "\"/>\n";
    svg << "<text x=\"" << 16 + w << "\" y=\"" << y + 13 << "\">" << bars[b].second << "  " << xml_escape(bars[b].first)
        << "</text>\n";
  }
  svg << "</svg>\n";
  write_file_atomic((fs::path(out_dir) / "preview.svg").string(), svg.str());
}

}  // namespace fpc
