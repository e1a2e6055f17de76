// The output formats of drumsim's listing commands (`get`, `list`, `sweep get`,
// `sweep list`; docs/cli.md, "Output formats"): -o text | json | csv | wide and
// --no-headers, and the table they print rows with.
//
// text: aligned columns, upper-case headers naming the unit (A_UM); wide: text
// with the wide-only columns too; csv: every column, snake_case headers with the
// unit (amplitude_um), RFC 4180 quoting, numbers in full precision; json: the
// command's own JSON (the proto's JSON mapping), never a table.
#ifndef DRUM_CLIENT_TABLE_OUTPUT_H_
#define DRUM_CLIENT_TABLE_OUTPUT_H_

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "base/status.h"

namespace drum::client {

enum class OutputFormat { kText, kJson, kCsv, kWide };

struct OutputOptions {
  std::string format = "text";
  bool no_headers = false;
  OutputFormat Format() const;
};

// Adds -o/--output text|json|csv|wide and --no-headers to `cmd`.
void AddOutputOptions(CLI::App* cmd, OutputOptions* options);

// INVALID_ARGUMENT if --no-headers was given with a format that prints no
// header row: json, and text/wide where `text_is_table` is false (`get`'s
// key-value view).
Status CheckNoHeaders(const OutputOptions& options, bool text_is_table);

struct TableColumn {
  std::string text_header;  // e.g. "A_UM"
  std::string csv_header;   // e.g. "amplitude_um"
  bool wide_only = false;   // shown by -o wide and csv, not by -o text
};

// A table of strings. A cell's text and CSV forms may differ (a duration "2m05s"
// in text, 125 in CSV); an empty cell is "-" in text and empty in CSV.
class Table {
 public:
  struct Cell {
    std::string text;
    std::string csv;  // the CSV form; the text form when built from one string
    Cell(std::string t) : text(t), csv(std::move(t)) {}  // NOLINT: implicit on purpose
    Cell(const char* t) : Cell(std::string(t)) {}        // NOLINT
    Cell(std::string t, std::string c) : text(std::move(t)), csv(std::move(c)) {}
  };

  explicit Table(std::vector<TableColumn> columns) : columns_(std::move(columns)) {}
  // One cell per column, in column order.
  void AddRow(std::vector<Cell> cells) { rows_.push_back(std::move(cells)); }

  // The table in `format` (text, wide or csv), every line ending in '\n'.
  std::string Render(OutputFormat format, bool headers) const;

 private:
  std::vector<TableColumn> columns_;
  std::vector<std::vector<Cell>> rows_;
};

// `value` with `digits` significant digits (%.*g); "" if it is not finite (an
// empty CSV cell), unless `absent` is given.
std::string CellNumber(double value, int digits, const std::string& absent = "");

}  // namespace drum::client

#endif  // DRUM_CLIENT_TABLE_OUTPUT_H_
