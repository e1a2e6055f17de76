#include "client/csv_table.h"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "client/cli_errors.h"

namespace drum::client {

std::string Trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

namespace {

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream is(line);
  while (std::getline(is, cell, ',')) out.push_back(Trim(cell));
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

}  // namespace

StatusOr<CsvTable> ReadCsv(const std::string& path, const std::string& flag) {
  std::ifstream in(path);
  if (!in) return FileError(flag + ": cannot open '" + path + "'");
  CsvTable t;
  t.path = path;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    std::vector<std::string> cells = SplitCsvLine(trimmed);
    if (t.header.empty()) {
      t.header = cells;
      continue;
    }
    if (cells.size() != t.header.size()) {
      std::ostringstream os;
      os << path << " line " << line_no << ": " << cells.size() << " fields, the header has "
         << t.header.size();
      return Status::InvalidArgument(os.str());
    }
    t.rows.push_back(std::move(cells));
    t.line_numbers.push_back(line_no);
  }
  if (t.header.empty()) return Status::InvalidArgument(path + ": no header row");
  return t;
}

int ColumnIndex(const CsvTable& t, const std::string& name) {
  for (size_t i = 0; i < t.header.size(); ++i) {
    if (t.header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

StatusOr<int> RequireColumn(const CsvTable& t, const std::string& name) {
  const int c = ColumnIndex(t, name);
  if (c < 0) {
    std::string have;
    for (const auto& h : t.header) have += (have.empty() ? "" : ",") + h;
    return Status::InvalidArgument(t.path + ": missing column '" + name + "' (header: " + have +
                                   ")");
  }
  return c;
}

StatusOr<double> CellNumber(const CsvTable& t, size_t row, int col) {
  const std::string& s = t.rows[row][col];
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v)) {
    std::ostringstream os;
    os << t.path << " line " << t.line_numbers[row] << ": column '" << t.header[col] << "' value '"
       << s << "' is not a finite number";
    return Status::InvalidArgument(os.str());
  }
  return v;
}

Status RowError(const CsvTable& t, size_t row, const std::string& column, double value,
                const std::string& allowed) {
  std::ostringstream os;
  os << t.path << " line " << t.line_numbers[row] << ": column '" << column << "' value " << value
     << " is out of range (allowed: " << allowed << ")";
  return Status::InvalidArgument(os.str());
}

StatusOr<std::vector<std::vector<double>>> ReadColumns(const CsvTable& t,
                                                       const std::vector<std::string>& names) {
  std::vector<int> cols;
  for (const auto& n : names) {
    StatusOr<int> c = RequireColumn(t, n);
    if (!c.ok()) return c.status();
    cols.push_back(*c);
  }
  std::vector<std::vector<double>> out;
  for (size_t r = 0; r < t.rows.size(); ++r) {
    std::vector<double> row;
    for (int c : cols) {
      StatusOr<double> v = CellNumber(t, r, c);
      if (!v.ok()) return v.status();
      row.push_back(*v);
    }
    out.push_back(std::move(row));
  }
  return out;
}

StatusOr<std::vector<std::string>> ReadRegimes(const CsvTable& t, const std::vector<size_t>& rows) {
  std::vector<std::string> regimes;
  const int col = ColumnIndex(t, "regime");
  if (col < 0) return regimes;
  for (size_t r : rows) {
    const std::string& v = t.rows[r][col];
    if (v != "" && v != "discrete" && v != "continuous" && v != "slipping") {
      return Status::InvalidArgument(
          t.path + " line " + std::to_string(t.line_numbers[r]) + ": regime = '" + v +
          "' is invalid (allowed: discrete, continuous, slipping, or empty)");
    }
    regimes.push_back(v == "slipping" ? "" : v);  // no Delta K_min: no veto either
  }
  return regimes;
}

}  // namespace drum::client
