#include "client/table_output.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace drum::client {

OutputFormat OutputOptions::Format() const {
  if (format == "json") return OutputFormat::kJson;
  if (format == "csv") return OutputFormat::kCsv;
  if (format == "wide") return OutputFormat::kWide;
  return OutputFormat::kText;
}

void AddOutputOptions(CLI::App* cmd, OutputOptions* options) {
  cmd->add_option("-o,--output", options->format,
                  "text (default), json (the proto's JSON mapping), csv (every column) or wide "
                  "(text with more columns)")
      ->check(CLI::IsMember({"text", "json", "csv", "wide"}));
  cmd->add_flag("--no-headers", options->no_headers,
                "leave out the header row (-o text, wide and csv tables)");
}

Status CheckNoHeaders(const OutputOptions& options, bool text_is_table) {
  if (!options.no_headers) return Status::Ok();
  const OutputFormat f = options.Format();
  if (f == OutputFormat::kJson || (!text_is_table && f != OutputFormat::kCsv)) {
    return Status::InvalidArgument(
        "--no-headers applies to tables; -o " + options.format +
        " prints none here (allowed: " + (text_is_table ? "-o text, wide or csv" : "-o csv") + ")");
  }
  return Status::Ok();
}

namespace {

std::string CsvQuote(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

}  // namespace

std::string Table::Render(OutputFormat format, bool headers) const {
  std::vector<size_t> shown;
  for (size_t c = 0; c < columns_.size(); ++c) {
    if (format != OutputFormat::kText || !columns_[c].wide_only) shown.push_back(c);
  }
  std::string out;
  if (format == OutputFormat::kCsv) {
    auto line = [&](auto cell_of) {
      for (size_t k = 0; k < shown.size(); ++k) {
        if (k) out += ',';
        out += CsvQuote(cell_of(shown[k]));
      }
      out += '\n';
    };
    if (headers) line([&](size_t c) { return columns_[c].csv_header; });
    for (const auto& row : rows_) line([&](size_t c) { return c < row.size() ? row[c].csv : ""; });
    return out;
  }
  std::vector<size_t> width(columns_.size(), 0);
  for (size_t c : shown) {
    if (headers) width[c] = columns_[c].text_header.size();
    for (const auto& row : rows_) {
      if (c < row.size()) width[c] = std::max(width[c], row[c].text.size());
    }
  }
  auto line = [&](auto cell_of) {
    std::string text;
    for (size_t k = 0; k < shown.size(); ++k) {
      std::string cell = cell_of(shown[k]);
      if (cell.empty()) cell = "-";
      if (k + 1 < shown.size()) cell.resize(std::max(cell.size(), width[shown[k]]), ' ');
      text += (k ? "  " : "") + cell;
    }
    out += text + '\n';
  };
  for (size_t c : shown) width[c] = std::max<size_t>(width[c], 1);  // "-" for empty
  if (headers) line([&](size_t c) { return columns_[c].text_header; });
  for (const auto& row : rows_) line([&](size_t c) { return c < row.size() ? row[c].text : ""; });
  return out;
}

std::string CellNumber(double value, int digits, const std::string& absent) {
  if (!std::isfinite(value)) return absent;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, value);
  return buf;
}

}  // namespace drum::client
